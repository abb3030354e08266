#!/usr/bin/env python3
"""LAMMPS reference check of demcal's repose heap (docs/repose.md, "LAMMPS reference check").

For points of the paper's Table 2 path (configs/soil_0_50.toml with X1-X3 of each point) and a
set of seeds, this runs the rising pour

  * in demcal with the LAMMPS-equivalent options (hysteretic JKR, `damping tsuji`, `rolling sds`,
    rescaled tangential spring; docs/physics.md §1.2, §2.4, §3.2),
  * in LAMMPS (`lmp`, Debian package `lammps`) from a deck written here for the same spec,
  * optionally in demcal with its defaults (`--defaults`),

scores every final state with demcal's own angle extraction and heap verdict (the LAMMPS dumps
through the ignored test `score_lammps_dumps` of tests/engine_lammps_options.rs), and prints a
table with every seed. Nothing here runs in CI.

    nice -n 15 python3 scripts/reference/lammps_repose.py --points 1,2,4 --seeds 4

If `lmp` is missing it is installed with apt-get (as root), or the script stops with a clean skip
(exit 0, "SKIP: ..."). Two traps of LAMMPS 2022 (the Debian build) are avoided: `atom_modify map
array` with repeated `fix pour` segfaults (no map is requested), and `fix pour` gives each grain
the velocity of a fall from the region's top, which is reset to rest after each insertion.
"""

import argparse
import csv
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TABLE2 = ROOT / "tests/data/paper/table2_steepest_ascent_soil_0_50.csv"
TEMPLATE = ROOT / "configs/soil_0_50.toml"
G = 9.81


def tsuji_alpha(e):
    """Tsuji's polynomial as LAMMPS evaluates it (docs/physics.md §1.2)."""
    return (1.2728 - 4.2783 * e + 11.087 * e**2 - 22.348 * e**3 + 27.467 * e**4
            - 18.022 * e**5 + 4.8218 * e**6)


def restitution_for_alpha(alpha):
    """The e whose α(e) is `alpha` (α falls monotonically on (0, 1])."""
    lo, hi = 1e-6, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if tsuji_alpha(mid) > alpha:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def ensure_lmp():
    if shutil.which("lmp"):
        return "lmp"
    if os.geteuid() == 0 and shutil.which("apt-get"):
        env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
        subprocess.run(["apt-get", "update"], check=False, env=env,
                       stdout=subprocess.DEVNULL)
        r = subprocess.run(["apt-get", "install", "-y", "--no-install-recommends", "lammps"],
                           env=env, stdout=subprocess.DEVNULL)
        if r.returncode == 0 and shutil.which("lmp"):
            return "lmp"
    print("SKIP: lmp (Debian package lammps) is not installed and cannot be installed here")
    sys.exit(0)


def run_lmp(lmp, deck, workdir, log):
    (workdir / "in.deck").write_text(deck)
    r = subprocess.run([lmp, "-in", "in.deck", "-log", log, "-screen", "none"], cwd=workdir)
    if r.returncode != 0:
        raise RuntimeError(f"lmp failed in {workdir} (see {workdir / log})")


def read_thermo_last(logfile, column):
    """Last value of a thermo column in a LAMMPS log."""
    header, last = None, None
    for line in Path(logfile).read_text().splitlines():
        parts = line.split()
        if parts and parts[0] == "Step":
            header = parts
            continue
        if header and len(parts) == len(header):
            try:
                last = dict(zip(header, map(float, parts)))
            except ValueError:
                header = None
    return last[column]


def tsuji_convention(lmp, workdir):
    """Rebound of a head-on pair and of a sphere on a plane at e = 0.5 in this LAMMPS build.

    LAMMPS after 2023 multiplies α(e) by √2 (and then rebounds at e, as demcal's tsuji does);
    the 2022 Debian build does not and rebounds at 0.616. Returns (pair, wall) factors by which
    α must be scaled in this build's input to get demcal's dashpot.
    """
    factors = []
    for wall in (False, True):
        d = workdir / ("conv_wall" if wall else "conv_pair")
        d.mkdir(parents=True, exist_ok=True)
        atoms = ("create_atoms 1 single 0 0 0.00101\nvelocity all set 0 0 -0.5\n" if wall else
                 "create_atoms 1 single -0.00101 0 0\ncreate_atoms 1 single 0.00101 0 0\n"
                 "group a id 1\ngroup b id 2\nvelocity a set 0.5 0 0\nvelocity b set -0.5 0 0\n")
        model = ("hertz 1.0e7 0.5 tangential linear_nohistory 0.0 0.0 damping tsuji")
        interact = (f"fix w all wall/gran granular {model} zplane 0.0 NULL\n" if wall else
                    "")
        measure = "variable vr equal vz[1]/0.5" if wall else "variable vr equal (vx[2]-vx[1])"
        deck = f"""units si
atom_style sphere
atom_modify map yes
boundary f f f
region box block -0.01 0.01 -0.01 0.01 -0.01 0.01
create_box 1 box
{atoms}set type 1 diameter 0.002
set type 1 density 2500
comm_modify vel yes
pair_style granular
pair_coeff * * {model}
{interact}fix 1 all nve/sphere
timestep 1e-8
{measure}
thermo_style custom step v_vr
thermo 1000
run 60000
"""
        run_lmp(lmp, deck, d, "log.lammps")
        e_out = read_thermo_last(d / "log.lammps", "v_vr")
        # 0.5 → e_out under α·s: find s with restitution(α(0.5)·s) = 0.5, i.e. the factor that
        # brings this build to e = 0.5: demcal needs α(e)·√2 (docs/physics.md §1.2).
        factors.append((e_out, math.sqrt(2.0) if abs(e_out - 0.616) < 0.01 else 1.0))
    return factors


def load_points():
    rows = []
    with open(TABLE2) as f:
        for r in csv.reader(f):
            if not r[0][:1].isdigit():
                continue
            rows.append(tuple(float(x) for x in r[1:5]))
    return rows


def spec_for(template, point, seed, options, sample_mass_g=None):
    gamma, e, mu_r, _ = point
    spec = json.loads(json.dumps(template))
    soil = spec["soil"]
    soil.update(surface_energy_j_m2=gamma, restitution=e, rolling_friction=mu_r)
    spec.update(seed=seed, threads=1)
    if sample_mass_g is not None:
        spec["sample_mass_g"] = sample_mass_g
    if options is not None:
        soil.update(options["soil"])
        spec["walls"] = options["walls"]
    return spec


def lammps_options(args, point):
    """The LAMMPS-equivalent soil and base-plate sheet for one point (docs/repose.md)."""
    _, _, mu_r, _ = point
    soil = {
        "jkr_form": "hysteretic",
        "damping_model": "tsuji",
        "adhesive_load": "thornton",
        "rolling_model": "sds",
        "rolling_stiffness_n_m": args.k_roll,
        "rolling_damping_n_s_m": args.gamma_roll,
        "rolling_friction": args.roll_cap_factor * mu_r,
        "tangential_rescale": True,
    }
    base = {
        "density_kg_m3": 7800.0, "shear_modulus_pa": 7e10, "poisson": 0.3,
        "restitution": 0.3, "static_friction": 0.9, "rolling_friction": 0.3,
        "rolling_model": "sds", "surface_energy_j_m2": 0.0, "damping_model": "tsuji",
        "rolling_stiffness_n_m": args.k_roll, "rolling_damping_n_s_m": args.gamma_roll,
        "tangential_rescale": True,
    }
    funnel = dict(base, restitution=0.5, static_friction=0.3, rolling_friction=0.05)
    return {"soil": soil, "walls": {"funnel": funnel, "base": base}}


def run_demcal(demcal, spec, workdir):
    workdir.mkdir(parents=True, exist_ok=True)
    (workdir / "spec.json").write_text(json.dumps(spec, indent=1))
    out = workdir / "result.json"
    r = subprocess.run([demcal, "run", str(workdir / "spec.json"), "--out", str(out)],
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        errors = [l for l in r.stderr.splitlines() if l.startswith("Error:")]
        return {"error": errors[0] if errors else "failed"}
    return json.loads(out.read_text())


def effective(a, b):
    return a * b / (a + b)


def lammps_deck(spec, result, seed, e_factor):
    """The rising pour of `spec` as a LAMMPS deck (SI units), scored afterwards by demcal."""
    soil, walls = spec["soil"], spec["walls"]
    base = walls["base"]
    h = spec.get("scaling_factor", 2.0)
    r_mean = soil["radius_m"] * h
    s = soil["radius_spread"]
    r_min, r_max = r_mean * (1 - s), r_mean * (1 + s)
    d = 2 * r_mean
    rho = soil["density_kg_m3"]
    g_s, nu_s = soil["shear_modulus_pa"], soil["poisson"]
    e_s = 2 * g_s * (1 + nu_s)
    e_star = 1 / (2 * (1 - nu_s**2) / e_s)
    g_star = 1 / (2 * (2 - nu_s) / g_s)
    gamma = soil["surface_energy_j_m2"] * h
    # Base plate (steel) against soil: explicit stiffnesses, no mixing rule of LAMMPS involved.
    e_w = 2 * base["shear_modulus_pa"] * (1 + base["poisson"])
    e_star_w = 1 / ((1 - nu_s**2) / e_s + (1 - base["poisson"]**2) / e_w)
    g_star_w = 1 / ((2 - nu_s) / g_s + (2 - base["poisson"]) / base["shear_modulus_pa"])

    def e_lmp(e):
        return restitution_for_alpha(tsuji_alpha(e) * e_factor[0]) if e_factor[0] != 1 else e

    def e_lmp_w(e):
        return restitution_for_alpha(tsuji_alpha(e) * e_factor[1]) if e_factor[1] != 1 else e

    tang = (f"tangential mindlin {8 * g_star:.10g} {math.sqrt(4 * g_star / e_star):.10g} "
            f"{soil['static_friction']}")
    roll = (f"rolling sds {soil['rolling_stiffness_n_m']} {soil['rolling_damping_n_s_m']} "
            f"{soil['rolling_friction']}")
    if gamma > 0:
        normal = f"jkr {e_s:.10g} {e_lmp(soil['restitution']):.10g} {nu_s} {gamma:.10g}"
    else:
        normal = f"hertz {4 / 3 * e_star:.10g} {e_lmp(soil['restitution']):.10g}"
    wall_model = (f"hertz {4 / 3 * e_star_w:.10g} {e_lmp_w(base['restitution']):.10g} "
                  f"tangential mindlin {8 * g_star_w:.10g} "
                  f"{math.sqrt(4 * g_star_w / e_star_w):.10g} {base['static_friction']} "
                  f"rolling sds {base['rolling_stiffness_n_m']} {base['rolling_damping_n_s_m']} "
                  f"{base['rolling_friction']} damping tsuji")
    pour = spec.get("pour", {})
    col_r = 0.5 * pour.get("stream_diameter_mm", 48.0) * 1e-3 - r_max
    col_h = pour.get("batch_height_d", 10.0) * d
    drop = pour.get("drop_height_d", 2.0) * d
    mean_volume = 4 / 3 * math.pi * r_mean**3 * (1 + s * s)
    per_batch = max(1, math.floor(pour.get("batch_packing", 0.15) * math.pi * col_r**2 * col_h
                                  / mean_volume))
    interval = math.sqrt(2 * (col_h + drop + d) / G)
    mean_mass = rho * mean_volume
    # demcal's step and count; if its run failed, 0.2 T_R of the smallest possible grain
    # (docs/physics.md §5.2) and the count that carries the sample mass.
    t_r = math.pi * r_min * math.sqrt(rho / g_s) / (0.1631 * nu_s + 0.8766)
    dt = result.get("time_step_s") or spec.get("time_step_fraction", 0.2) * t_r
    n = result.get("particles") or max(1, round(spec.get("sample_mass_g", 1000.0) * 1e-3
                                                 / mean_mass))
    rest = spec.get("rest", {})
    ke_thr = rest.get("ke_ratio", 1e-3) * mean_mass * G * d
    tol = rest.get("height_tolerance_d", 0.5) * d
    check = rest.get("check_every_s", 0.01)
    hold = round(rest.get("hold_s", 0.1) / check)
    max_checks = math.ceil(rest.get("max_time_s", 6.0) / check)
    n_check = max(1, round(check / dt))
    n_interval = max(2, round(interval / dt))
    lines = [f"""# demcal rising pour, seed {seed}: written by scripts/reference/lammps_repose.py
units si
atom_style sphere
boundary f f f
comm_modify vel yes
region box block -0.4 0.4 -0.4 0.4 -0.01 0.8 units box
create_box 1 box
neighbor {0.25 * d:.6g} bin
neigh_modify delay 0 every 1 check yes
pair_style granular
pair_coeff 1 1 {normal} damping tsuji {tang} {roll}
fix grav all gravity {G} vector 0 0 -1
fix base all wall/gran granular {wall_model} zplane 0.0 NULL
fix nve all nve/sphere
timestep {dt:.10g}
compute rad all property/atom radius
variable top_atom atom z+c_rad
variable aid atom id
compute top all reduce max v_top_atom
compute maxid all reduce max v_aid
compute ke all ke
variable top equal (c_top>0)*c_top
variable keper equal c_ke/(atoms+1.0e-9)
thermo_style custom step atoms c_top c_maxid c_ke v_keper
thermo_modify lost ignore norm no
thermo {n_interval}
"""]
    # fix pour can place fewer grains than asked ("Less insertions than requested"): each
    # batch asks for what is still missing, until the sample is complete.
    lines.append(f"""run 0
variable k loop 100000
label pour
if "$(atoms) >= {n}" then "jump SELF poured"
variable cnt equal $({per_batch}-(atoms+{per_batch}>{n})*(atoms+{per_batch}-{n}))
variable zlo equal $(v_top+{drop + r_max:.8g})
variable zhi equal $(v_zlo+{col_h:.8g})
variable first equal $((atoms>0)*c_maxid+0)
variable pseed equal $({seed * 7919}+v_k)
region col cylinder z 0 0 {col_r:.8g} ${{zlo}} ${{zhi}} units box
fix pour all pour ${{cnt}} 1 ${{pseed}} region col diam range {2 * r_min:.8g} {2 * r_max:.8g} dens {rho} {rho} vol 0.45 500
run 1
group new id > ${{first}}
velocity new set 0.0 0.0 0.0
unfix pour
group new delete
region col delete
run {n_interval - 1}
next k
jump SELF pour
label poured
""")
    lines.append(f"""thermo {n_check}
variable held equal 0
variable href equal $(v_top)
variable dh equal abs(v_top-v_href)
variable it loop {max_checks}
label rest
run {n_check}
if "${{keper}} < {ke_thr:.10g} && ${{dh}} < {tol:.10g}" then "variable held equal $(v_held+1)" else "variable held equal 0" "variable href equal $(v_top)"
if "${{held}} >= {hold}" then "jump SELF done"
next it
jump SELF rest
label done
print "REST held=${{held}} time=$(time)"
write_dump all custom final.dump id x y z radius modify sort id
""")
    return "".join(lines)


def score_dumps(dumps):
    """demcal's extraction and heap verdict on LAMMPS dumps (the ignored scoring test)."""
    env = dict(os.environ, DEMCAL_LAMMPS_DUMPS=",".join(str(p) for p in dumps))
    test = ["--ignored", "score_lammps_dumps", "--nocapture"]
    scorer = os.environ.get("DEMCAL_SCORER")
    cmd = ([scorer] + test if scorer else
           ["cargo", "test", "--release", "--test", "engine_lammps_options", "--"] + test)
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    scores = {}
    for line in r.stdout.splitlines() + r.stderr.splitlines():
        if line.startswith("SCORE "):
            v = json.loads(line[6:])
            scores[v["file"]] = v
    if not scores:
        raise RuntimeError("scoring produced nothing:\n" + r.stderr[-2000:])
    return scores


def mean_sd(xs):
    if not xs:
        return float("nan"), float("nan")
    return statistics.mean(xs), (statistics.stdev(xs) if len(xs) > 1 else 0.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--points", default="1,2,4", help="Table 2 points (1-6)")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--k-roll", type=float, default=1000.0, help="sds k_roll (N/m)")
    ap.add_argument("--gamma-roll", type=float, default=0.5, help="sds gamma_roll (N s/m)")
    ap.add_argument("--roll-cap-factor", type=float, default=2.0,
                    help="mu_roll = factor * mu_r (2: sds's cap R* mu_roll F equals Type A's "
                         "mu_r F R for two equal grains)")
    ap.add_argument("--defaults", action="store_true", help="also run demcal with its defaults")
    ap.add_argument("--sample-mass-g", type=float, default=None,
                    help="override sample_mass_g (default: the config's 1000 g, 1420 grains)")
    ap.add_argument("--out", default=str(ROOT / "target/lammps_reference"))
    ap.add_argument("--no-build", action="store_true",
                    help="use target/release/demcal as it is; DEMCAL_SCORER may name a built "
                         "engine_lammps_options test binary to score with")
    args = ap.parse_args()

    lmp = ensure_lmp()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if not args.no_build:
        subprocess.run(["cargo", "build", "--release"], cwd=ROOT, check=True)
    demcal = str(ROOT / "target/release/demcal")
    template = tomllib.loads(TEMPLATE.read_text())
    conv = tsuji_convention(lmp, out)
    print(f"tsuji in this lmp: e 0.5 rebounds at {conv[0][0]:.4f} (pair), {conv[1][0]:.4f} "
          f"(wall); alpha scaled by {conv[0][1]:.4f} / {conv[1][1]:.4f} in the decks")
    factors = (conv[0][1], conv[1][1])
    points = load_points()
    rows = []
    for p in [int(x) for x in args.points.split(",")]:
        point = points[p - 1]
        opts = lammps_options(args, point)
        cell = {"demcal": [], "lammps": [], "defaults": []}
        dumps = {}
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            wd = out / f"p{p}_s{seed}"
            spec = spec_for(template, point, seed, opts, args.sample_mass_g)
            res = run_demcal(demcal, spec, wd / "demcal")
            cell["demcal"].append((seed, res))
            if "error" in res:
                print(f"point {p} seed {seed}: demcal: {res['error']}", flush=True)
            lw = wd / "lammps"
            lw.mkdir(parents=True, exist_ok=True)
            run_lmp(lmp, lammps_deck(spec, res, seed, factors), lw, "log.lammps")
            dumps[seed] = lw / "final.dump"
            if args.defaults:
                cell["defaults"].append(
                    (seed, run_demcal(demcal, spec_for(template, point, seed, None,
                                                       args.sample_mass_g), wd / "defaults")))
            print(f"point {p} seed {seed}: demcal {res.get('angle_deg', float('nan')):.2f}",
                  flush=True)
        scores = score_dumps(list(dumps.values())) if dumps else {}
        for seed, path in dumps.items():
            cell["lammps"].append((seed, scores.get(str(path), {"error": "not scored"})))
        rows.append((p, point, cell))
        (out / f"p{p}.json").write_text(json.dumps(
            {k: [(s, {kk: v.get(kk) for kk in ("angle_deg", "angles_deg", "angle_sd_deg",
                                                 "heap", "error", "at_rest", "formed")})
                 for s, v in c] for k, c in cell.items()}, indent=1))
    print_table(rows, args)


def angles(cell):
    """Seeds and angles of runs whose heap formed (demcal fails a run without one)."""
    out = []
    for seed, r in cell:
        if "error" in r or r.get("angle_deg") is None:
            out.append((seed, None))
        elif r.get("formed") is False:
            out.append((seed, None))
        else:
            out.append((seed, r["angle_deg"]))
    return out


def print_table(rows, args):
    print()
    print(f"k_roll {args.k_roll} N/m, gamma_roll {args.gamma_roll} N s/m, "
          f"mu_roll = {args.roll_cap_factor} mu_r")
    head = "| point | γ | e | μ_r | EDEM | demcal, LAMMPS options | LAMMPS | difference ± 2 SE |"
    if args.defaults:
        head += " demcal defaults |"
    print(head)
    print("|" + " --- |" * (head.count("|") - 1))
    for p, (gamma, e, mu_r, edem), cell in rows:
        a = angles(cell["demcal"])
        b = angles(cell["lammps"])
        va = [x for _, x in a if x is not None]
        vb = [x for _, x in b if x is not None]
        (ma, sa), (mb, sb) = mean_sd(va), mean_sd(vb)
        se = math.sqrt(sa**2 / max(len(va), 1) + sb**2 / max(len(vb), 1))
        if len(va) < 2 or len(vb) < 2:
            verdict = "n/a (fewer than 2 heaps on a side)"
        else:
            verdict = "agree" if abs(ma - mb) <= 2 * se else "differ"

        def fmt(vals, m, sd):
            per = " / ".join("no heap" if x is None else f"{x:.2f}" for _, x in vals)
            return f"{m:.2f} ± {sd:.2f}° ({per})"
        line = (f"| {p} | {gamma} | {e} | {mu_r} | {edem}° | {fmt(a, ma, sa)} | {fmt(b, mb, sb)} "
                f"| {ma - mb:+.2f} ± {2 * se:.2f}° {verdict} |")
        if args.defaults:
            c = angles(cell["defaults"])
            vc = [x for _, x in c if x is not None]
            line += f" {fmt(c, *mean_sd(vc))} |"
        print(line)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"seeds {list(seeds)}; per-seed angles in order")


if __name__ == "__main__":
    main()
