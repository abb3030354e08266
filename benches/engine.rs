//! `cargo bench --bench engine`: the reference scenario of docs/perf/engine.md (10k bed,
//! `hm` and `jkr`, 1 and 2 threads), one JSON line per configuration — the same code path as
//! `demcal bench`. Set `DEMCAL_BENCH_PACKING` to use another packing file.

use demcal::dem::benchmark::{self, BenchConfig, Variant};

fn main() {
    let path = std::env::var("DEMCAL_BENCH_PACKING")
        .unwrap_or_else(|_| "../shared/bench/packing_10k.csv".into());
    let Ok(bytes) = std::fs::read(&path) else {
        eprintln!("engine bench: packing {path} not found; set DEMCAL_BENCH_PACKING");
        return;
    };
    let packing = match benchmark::read_packing(&bytes, path.ends_with(".gz")) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("engine bench: {e}");
            return;
        }
    };
    let box_side_m = benchmark::box_side_for(&packing);
    for variant in [Variant::Hm, Variant::Jkr] {
        for threads in [1, 2] {
            let config = BenchConfig {
                variant,
                packing: packing.clone(),
                box_side_m,
                threads,
                warmup_steps: 1000,
                timed_steps: 2000,
            };
            match benchmark::run(&config) {
                Ok(r) => println!("{}", serde_json::to_string(&r).unwrap_or_default()),
                Err(e) => eprintln!("engine bench {} x{threads}: {e}", variant.as_str()),
            }
        }
    }
}
