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

/// Render template `name` with `ctx`.
pub fn render(name: &str, ctx: minijinja::Value) -> Result<String, minijinja::Error> {
    env().get_template(name)?.render(ctx)
}
