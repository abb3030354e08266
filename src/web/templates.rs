//! The page templates (`templates/*.html`), compiled into the binary and parsed once.
//! Auto-escaping is on for every `.html` template (minijinja's default for that extension).

use std::sync::OnceLock;

use minijinja::Environment;

const TEMPLATES: &[(&str, &str)] = &[
    ("layout.html", include_str!("../../templates/layout.html")),
    ("macros.html", include_str!("../../templates/macros.html")),
    ("jobs.html", include_str!("../../templates/jobs.html")),
    ("job.html", include_str!("../../templates/job.html")),
    (
        "campaigns.html",
        include_str!("../../templates/campaigns.html"),
    ),
    (
        "campaign.html",
        include_str!("../../templates/campaign.html"),
    ),
    (
        "parameter_sets.html",
        include_str!("../../templates/parameter_sets.html"),
    ),
    (
        "parameter_set.html",
        include_str!("../../templates/parameter_set.html"),
    ),
    ("gap.html", include_str!("../../templates/gap.html")),
    (
        "measurements.html",
        include_str!("../../templates/measurements.html"),
    ),
    ("login.html", include_str!("../../templates/login.html")),
    ("error.html", include_str!("../../templates/error.html")),
];

fn env() -> &'static Environment<'static> {
    static ENV: OnceLock<Environment<'static>> = OnceLock::new();
    ENV.get_or_init(|| {
        let mut env = Environment::new();
        env.set_formatter(format_value);
        for (name, source) in TEMPLATES {
            // The templates are part of the source tree; a syntax error in one is a bug that
            // the web tests catch (every page is rendered there), and the page says so.
            if let Err(e) = env.add_template(name, source) {
                tracing::error!(template = name, error = %e, "dashboard template does not parse");
            }
        }
        env
    })
}

/// How a value is written into a page: nothing for `none`/undefined (a missing error or note is an
/// empty cell, not the word "none"), and in HTML templates every value not marked safe escaped
/// with [`crate::plot::escape`] (`& < > " '`). minijinja's own HTML escaping also turns `/` into
/// `&#x2f;`, which is harmless but makes every path in the served markup unreadable.
fn format_value(
    out: &mut minijinja::Output<'_>,
    state: &minijinja::State<'_, '_>,
    value: &minijinja::Value,
) -> Result<(), minijinja::Error> {
    if value.is_none() || value.is_undefined() {
        return Ok(());
    }
    if matches!(state.auto_escape(), minijinja::AutoEscape::Html) && !value.is_safe() {
        out.write_str(&crate::plot::escape(&value.to_string()))
            .map_err(|e| minijinja::Error::new(minijinja::ErrorKind::WriteFailure, e.to_string()))
    } else {
        minijinja::escape_formatter(out, state, value)
    }
}

/// Render template `name` with `ctx`.
pub fn render(name: &str, ctx: minijinja::Value) -> Result<String, minijinja::Error> {
    env().get_template(name)?.render(ctx)
}
