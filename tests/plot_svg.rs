//! The shared SVG module produces well-formed XML for every chart type, escapes text, and survives
//! hostile data (NaN, empty series, constant fields).

use demcal::plot::{self, BarChart, Chart, Contour, Plot};

/// A strict-enough XML 1.0 well-formedness check: one root element, balanced and properly nested
/// tags, quoted attributes without `<`, and every `&` starting a known entity.
fn check_xml(doc: &str) -> Result<usize, String> {
    let b = doc.as_bytes();
    let mut i = 0;
    let mut stack: Vec<String> = Vec::new();
    let mut roots = 0;
    let mut elements = 0;
    let entity_ok = |s: &str| -> bool {
        ["&amp;", "&lt;", "&gt;", "&quot;", "&apos;"]
            .iter()
            .any(|e| s.starts_with(e))
            || (s.starts_with("&#") && s[2..].find(';').is_some_and(|k| k > 0))
    };
    while i < b.len() {
        if b[i] == b'<' {
            if doc[i..].starts_with("<?") {
                let end = doc[i..].find("?>").ok_or("unterminated <?")?;
                i += end + 2;
                continue;
            }
            if doc[i..].starts_with("<!--") {
                let end = doc[i..].find("-->").ok_or("unterminated comment")?;
                i += end + 3;
                continue;
            }
            let closing = b.get(i + 1) == Some(&b'/');
            let mut j = i + 1 + closing as usize;
            let name_start = j;
            while j < b.len()
                && (b[j].is_ascii_alphanumeric() || b[j] == b'-' || b[j] == b':' || b[j] == b'_')
            {
                j += 1;
            }
            let name = &doc[name_start..j];
            if name.is_empty() {
                return Err(format!("empty tag name at {i}"));
            }
            let mut quote: Option<u8> = None;
            while j < b.len() {
                match (quote, b[j]) {
                    (None, b'"') | (None, b'\'') => quote = Some(b[j]),
                    (Some(q), c) if c == q => quote = None,
                    (Some(_), b'<') => return Err(format!("'<' in attribute of <{name}> at {j}")),
                    (Some(_), b'&') if !entity_ok(&doc[j..]) => {
                        return Err(format!("bare '&' in attribute at {j}"));
                    }
                    (None, b'>') => break,
                    _ => {}
                }
                j += 1;
            }
            if j >= b.len() {
                return Err(format!("unterminated tag <{name}>"));
            }
            let self_closing = b[j - 1] == b'/';
            if closing {
                let open = stack
                    .pop()
                    .ok_or(format!("</{name}> without opening tag"))?;
                if open != name {
                    return Err(format!("</{name}> closes <{open}>"));
                }
            } else {
                elements += 1;
                if stack.is_empty() {
                    roots += 1;
                }
                if !self_closing {
                    stack.push(name.to_string());
                }
            }
            i = j + 1;
        } else {
            if b[i] == b'&' && !entity_ok(&doc[i..]) {
                return Err(format!("bare '&' in text at {i}"));
            }
            if b[i] == b'>' && !stack.is_empty() {
                // '>' in text is legal XML but our escaper always writes &gt;
                return Err(format!("raw '>' in text at {i}"));
            }
            if stack.is_empty() && !b[i].is_ascii_whitespace() {
                return Err(format!("text outside the root at {i}"));
            }
            i += 1;
        }
    }
    if !stack.is_empty() {
        return Err(format!("unclosed <{}>", stack.join("> <")));
    }
    if roots != 1 {
        return Err(format!("{roots} root elements"));
    }
    Ok(elements)
}

#[test]
fn checker_rejects_broken_documents() {
    assert!(check_xml("<svg><g></svg>").is_err());
    assert!(check_xml("<svg>a & b</svg>").is_err());
    assert!(check_xml("<svg><text>a < b</text></svg>").is_err());
    assert!(check_xml("<svg/><svg/>").is_err());
    assert!(check_xml("<svg a=\"1\"><g/>x &amp; y</svg>").is_ok());
}

#[test]
fn chart_is_valid_xml_and_escapes_text() {
    let svg = Chart::new("F < 5 & p > 0.1 \"quoted\"")
        .x_label("x <mm>")
        .y_label("y & z")
        .line(
            "a<b",
            &[(0.0, 1.0), (1.0, 2.0), (f64::NAN, 3.0), (3.0, 2.5)],
        )
        .dashed_line("fit", &[(0.0, 1.1), (3.0, 2.4)])
        .points_with_errors(
            "runs & reps",
            &[(0.5, 1.5), (2.0, f64::INFINITY)],
            &[0.2, 0.3],
        )
        .hline("target", 2.0)
        .vline("", 1.5)
        .to_svg();
    let elements = check_xml(&svg).unwrap_or_else(|e| panic!("{e}\n{svg}"));
    assert!(elements > 20);
    assert!(svg.contains("F &lt; 5 &amp; p &gt; 0.1 &quot;quoted&quot;"));
    assert!(svg.contains("a&lt;b"));
    assert!(!svg.contains("NaN") && !svg.contains("inf"));
    // The NaN breaks the line into two paths.
    assert_eq!(svg.matches("stroke-width=\"2\"/>").count() - 1, 2);
}

#[test]
fn charts_are_deterministic() {
    let mk = || {
        Chart::new("t")
            .line("l", &[(0.0, 0.0), (1.0, 1.0)])
            .to_svg()
    };
    assert_eq!(mk(), mk());
}

#[test]
fn empty_and_degenerate_inputs_still_render() {
    for svg in [
        Chart::new("empty").to_svg(),
        Chart::new("one point").points("p", &[(1.0, 1.0)]).to_svg(),
        BarChart::new("no bars").to_svg(),
        Contour::from_fn("flat", (0.0, 1.0), (0.0, 1.0), 5, |_, _| 3.0).to_svg(),
        Contour::new(
            "ragged",
            &[0.0, 1.0, 2.0],
            &[0.0, 1.0],
            vec![vec![1.0, 2.0]],
        )
        .to_svg(),
    ] {
        check_xml(&svg).unwrap_or_else(|e| panic!("{e}\n{svg}"));
    }
}

#[test]
fn bar_chart_valid_with_negative_values() {
    let svg = BarChart::new("Effects")
        .y_label("coefficient")
        .bar("X1", 2.38)
        .bar_with_error("X3", -0.645, 0.3)
        .colour("#d62728")
        .bar("X1^2 & more", -1.05)
        .reference_line("zero <line>", 0.5)
        .to_svg();
    check_xml(&svg).unwrap_or_else(|e| panic!("{e}\n{svg}"));
    assert_eq!(svg.matches("<rect").count(), 2 + 3); // background + frame + three bars
    assert!(svg.contains("X1^2 &amp; more"));
}

#[test]
fn contour_has_labelled_levels_and_valid_xml() {
    let c = Contour::from_fn("Eq. 11 & friends", (-1.0, 1.0), (-1.0, 1.0), 31, |x, y| {
        45.288 + 2.381 * x + 1.576 * y
    })
    .x_label("X1")
    .y_label("X2")
    .z_label("deg")
    .points("runs", &[(0.0, 0.0), (1.0, 1.0)])
    .marker("optimum <here>", (0.5, 0.2));
    let levels = c.level_values();
    // Range ≈ 41.33..49.24: interior nice levels 42..49 step 1.
    assert_eq!(levels, vec![42.0, 43.0, 44.0, 45.0, 46.0, 47.0, 48.0, 49.0]);
    let svg = c.to_svg();
    check_xml(&svg).unwrap_or_else(|e| panic!("{e}\n{svg}"));
    for l in ["42", "45", "49"] {
        assert!(
            svg.contains(&format!(">{l}</text>")),
            "level {l} not labelled"
        );
    }
    let custom = Contour::from_fn("", (0.0, 1.0), (0.0, 1.0), 5, |x, _| x).levels(&[0.25, 0.75]);
    assert_eq!(custom.level_values(), vec![0.25, 0.75]);
}

#[test]
fn stack_makes_one_document_with_unique_ids() {
    let a = Chart::new("a").line("l", &[(0.0, 0.0), (1.0, 1.0)]);
    let b = Chart::new("b")
        .points("p", &[(0.0, 0.0), (1.0, 1.0)])
        .size(500.0, 300.0);
    let c = BarChart::new("c").bar("x", 1.0);
    let svg = plot::stack(&[&a, &b, &c]);
    check_xml(&svg).unwrap_or_else(|e| panic!("{e}\n{svg}"));
    assert_eq!(svg.matches("<svg").count(), 1);
    assert!(svg.contains("height=\"1100\""));
    let ids: Vec<&str> = svg
        .match_indices("id=\"")
        .map(|(k, _)| &svg[k..k + 16])
        .collect();
    let mut unique = ids.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(ids.len(), unique.len(), "{ids:?}");
}

/// Writes sample plots to $DEMCAL_PLOT_DIR for eyeballing (no-op otherwise).
#[test]
fn write_samples_when_asked() {
    let Ok(dir) = std::env::var("DEMCAL_PLOT_DIR") else {
        return;
    };
    let chart = Chart::new("Force–displacement")
        .x_label("displacement (mm)")
        .y_label("force (N)")
        .points_with_errors(
            "measured",
            &[(0.0, 0.0), (1.0, 2.1), (2.0, 3.9)],
            &[0.1, 0.2, 0.2],
        )
        .dashed_line("model", &[(0.0, 0.0), (2.0, 4.0)])
        .hline("peak", 1.877);
    let bars = BarChart::new("Explained share")
        .y_label("%")
        .bar("rolling", 61.0)
        .bar("JKR", 12.5)
        .bar_with_error("neg", -5.0, 2.0);
    let c = Contour::from_fn("Eq. 11", (-1.0, 1.0), (-1.0, 1.0), 41, |x, y| {
        45.288 + 2.381 * x + 1.576 * y + 0.925 * x * y - 1.0465 * x * x + 0.9585 * y * y
    })
    .x_label("X1")
    .y_label("X2")
    .z_label("deg")
    .points("runs", &[(0.0, 0.0), (1.0, 1.0)])
    .marker("optimum", (0.5, 0.2));
    std::fs::write(
        format!("{dir}/stack.svg"),
        plot::stack(&[&chart, &bars, &c]),
    )
    .unwrap();
}

/// One `<text>` element's estimated box in document coordinates: (x0, x1, y0, y1, content).
type TextBox = (f64, f64, f64, f64, String);

fn attr(tag: &str, name: &str) -> Option<String> {
    let key = format!(" {name}=\"");
    let i = tag.find(&key)? + key.len();
    let j = tag[i..].find('"')?;
    Some(tag[i..i + j].to_string())
}

fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

/// Every `<text>` of a document with its estimated extent: width `textLength` where set, else
/// characters × [`plot::CHAR_EM`] × font size (12 px unless set); height a font size above the
/// baseline and 0.3 of one below; `rotate(-90 …)` turns the extent vertical; enclosing
/// `<g transform="translate(0 y)">` panels shift it down.
fn text_boxes(doc: &str) -> Vec<TextBox> {
    let mut out = Vec::new();
    let mut offsets: Vec<f64> = Vec::new();
    let mut i = 0;
    while let Some(k) = doc[i..].find('<') {
        let at = i + k;
        let end = at + doc[at..].find('>').expect("closed tag");
        let tag = &doc[at..=end];
        if tag.starts_with("<g") {
            let dy = attr(tag, "transform")
                .and_then(|t| {
                    let t = t.strip_prefix("translate(")?.strip_suffix(')')?.to_string();
                    t.split_whitespace().nth(1)?.parse::<f64>().ok()
                })
                .unwrap_or(0.0);
            offsets.push(dy);
        } else if tag.starts_with("</g") {
            offsets.pop();
        } else if tag.starts_with("<text") {
            let close = end + doc[end..].find("</text>").expect("closed text");
            let content = unescape(&doc[end + 1..close]);
            let num = |n: &str, d: f64| attr(tag, n).and_then(|v| v.parse().ok()).unwrap_or(d);
            let font = num("font-size", 12.0);
            let w = attr(tag, "textLength")
                .and_then(|v| v.parse().ok())
                .unwrap_or(content.chars().count() as f64 * plot::CHAR_EM * font);
            let (x, y) = (num("x", 0.0), num("y", 0.0) + offsets.iter().sum::<f64>());
            let anchor = attr(tag, "text-anchor").unwrap_or_else(|| "start".into());
            let (a, b) = match anchor.as_str() {
                "middle" => (-w / 2.0, w / 2.0),
                "end" => (-w, 0.0),
                _ => (0.0, w),
            };
            let rotated = attr(tag, "transform").is_some_and(|t| t.starts_with("rotate(-90"));
            out.push(if rotated {
                (x - font, x + 0.3 * font, y - b, y - a, content)
            } else {
                (x + a, x + b, y - font, y + 0.3 * font, content)
            });
            i = close;
            continue;
        }
        i = end + 1;
    }
    out
}

fn view_box(doc: &str) -> (f64, f64) {
    let vb = attr(&doc[doc.find("<svg").unwrap()..], "viewBox").expect("viewBox");
    let v: Vec<f64> = vb.split_whitespace().map(|s| s.parse().unwrap()).collect();
    (v[2], v[3])
}

fn assert_text_inside(doc: &str) {
    let (w, h) = view_box(doc);
    let boxes = text_boxes(doc);
    assert!(!boxes.is_empty());
    for (x0, x1, y0, y1, t) in boxes {
        assert!(
            x0 >= -0.5 && x1 <= w + 0.5 && y0 >= -0.5 && y1 <= h + 0.5,
            "{t:?} at x {x0:.1}..{x1:.1}, y {y0:.1}..{y1:.1} leaves the {w} × {h} viewBox"
        );
    }
}

/// The Korla worked example's stored report (`docs/data/gap_korla_report.json`, written before
/// points carried their conditions) and the same report with conditions, the open-world
/// candidates' long labels and many candidates: no text leaves the figure, and the layers are
/// numbered by depth, not by name.
#[test]
fn korla_report_plot_keeps_every_text_inside_and_orders_layers_by_depth() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/docs/data/gap_korla_report.json"
    ))
    .expect("the Korla report is committed");
    let stored: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut with_conditions = stored.clone();
    for p in with_conditions["plot"]["points"].as_array_mut().unwrap() {
        let id = p["measurement"].as_str().unwrap().to_string();
        if let Some(layer) = id.strip_prefix("repose ") {
            let depth = demcal::gap::measurements::numeric_covariate(&serde_json::json!(layer));
            p["experiment"] = "repose".into();
            p["conditions"] = serde_json::json!({"layer": layer, "depth_mm": depth});
        } else {
            p["experiment"] = id.clone().into();
        }
    }
    let long = "surface_energy saturating in depth_mm (scale 50), from the open-world search of a very long model name";
    let cands = with_conditions["candidates"].as_array_mut().unwrap();
    for k in 0..5 {
        cands.push(
            serde_json::json!({"mechanism": format!("law{k}"), "label": long,
            "explained_by": "refit", "explained_fraction": 0.1 * k as f64}),
        );
    }
    for doc in [&stored, &with_conditions] {
        let svg = demcal::gap::svg::report_svg_from_json(doc).expect("a report plot");
        check_xml(&svg).unwrap();
        assert_text_inside(&svg);
        let key: Vec<&str> = [
            "repose 0-50",
            "repose 50-100",
            "repose 100-150",
            "repose 150-200",
        ]
        .iter()
        .map(|id| {
            let at = svg
                .find(&format!("= {id} "))
                .unwrap_or_else(|| panic!("{id} in the key"));
            &svg[at - 3..at]
        })
        .collect();
        let numbers: Vec<usize> = key
            .iter()
            .map(|s| s.trim_start_matches('>').trim().parse().unwrap())
            .collect();
        assert_eq!(numbers, vec![1, 2, 3, 4], "layers by depth: {key:?}");
    }
}

/// A chart whose axis labels, legend entries and bar labels are longer than the figure: all of
/// it stays inside, and a legend entry is wrapped, not cut ("demcal, rising pour (…").
#[test]
fn long_labels_and_legends_stay_inside_the_figure() {
    let long = "demcal, rising pour (tiny heap, 290 grains, seeds 1-4, γ refitted) against the measured angle";
    let c = Chart::new("Measured vs simulated")
        .x_label(&long.repeat(2))
        .y_label(&long.repeat(2))
        .size(500.0, 300.0)
        .points(long, &[(1.0, 2.0), (2.0, 3.0)])
        .line("baseline", &[(1.0, 1.0), (2.0, 2.0)])
        .hline(long, 2.5);
    let svg = c.to_svg();
    check_xml(&svg).unwrap();
    assert_text_inside(&svg);
    assert!(
        svg.contains("against the measured angle"),
        "the legend keeps its end"
    );
    assert!(!svg.contains('…'));
    let mut bars = BarChart::new("Share of the misfit").size(400.0, 260.0);
    for k in 0..6 {
        bars = bars.bar(&format!("{long} {k}"), 10.0 * k as f64);
    }
    let svg = bars.to_svg();
    check_xml(&svg).unwrap();
    assert_text_inside(&svg);
}
