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
