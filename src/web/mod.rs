//! The lab's dashboard: server-rendered HTML pages at `/` over the same store as the API — jobs
//! (filter, pagination, live progress), a job (spec, result, its experiment's plot), campaigns
//! (stage, runs, fits with ANOVA, surfaces, optimum, verification, the parameter set produced),
//! parameter sets with their lineage, gap reports and measurements — with CSV/JSON downloads.
//!
//! Rendering is minijinja with the templates in `templates/` compiled into the binary and HTML
//! auto-escaping on (every value from the store is escaped; only SVG and report fragments built
//! by [`crate::plot`] and [`crate::api::report`], which escape their own text, are marked safe).
//! The only script is `static/live.js`: an `EventSource` on `/api/v1/events` that updates rows in
//! place. The Content-Security-Policy allows scripts from this origin only, so even a value that
//! escaped escaping could not run.
//!
//! Access follows the API's rules ([`crate::api::auth`]): with tokens off every page is open; with
//! tokens on a page needs a `read` token and a cancel button `submit`, presented as a bearer
//! header or as the `demcal_session` cookie set by the login form (HttpOnly, SameSite=Strict):
//! a session id stored hashed, never the token itself, ending at logout, at
//! `auth.session_hours` or with its token. Every state-changing form (cancel, login, logout)
//! carries a CSRF token — with tokens on or off, since with tokens off any page could otherwise
//! post to the server on a visitor's behalf: the HMAC, under a key drawn at start, of a random
//! nonce kept in the `demcal_csrf` cookie (HttpOnly, SameSite=Strict) and of the login session.
//! Login and logout draw a new nonce, so a token seen before a login is worthless after it. A
//! forged form has neither the cookie (SameSite) nor a matching token (the key), and an `Origin`
//! or `Sec-Fetch-Site` naming another site is refused as well.

mod pages;
mod templates;

use std::sync::Arc;

use axum::Router;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{Html, IntoResponse, Redirect, Response};
use axum::routing::{get, post};
use hmac::{Hmac, Mac};
use rand::RngCore;
use sha2::Sha256;

use crate::api::ApiError;
use crate::api::AppState;
use crate::api::auth::{SESSION_COOKIE, bearer, cookie};
use crate::store::{Role, StoreError};

/// The CSRF nonce cookie.
pub const CSRF_COOKIE: &str = "demcal_csrf";

/// What the page handlers share: the API's state and the CSRF key.
#[derive(Clone)]
pub struct Web {
    pub app: AppState,
    csrf_key: Arc<[u8; 32]>,
}

/// The dashboard's routes (none under `/api`, so the API's route table and OpenAPI file stay the
/// API's own).
pub fn router(app: AppState) -> Router {
    let mut key = [0u8; 32];
    rand::rngs::OsRng.fill_bytes(&mut key);
    let web = Web {
        app,
        csrf_key: Arc::new(key),
    };
    Router::new()
        .route("/", get(pages::home))
        .route("/jobs", get(pages::jobs))
        .route("/jobs/{id}", get(pages::job))
        .route("/jobs/{id}/result.json", get(pages::job_result))
        .route("/jobs/{id}/cancel", post(pages::cancel_job))
        .route("/campaigns", get(pages::campaigns))
        .route("/campaigns/{id}", get(pages::campaign))
        .route("/campaigns/{id}/runs.csv", get(pages::campaign_csv))
        .route("/campaigns/{id}/campaign.json", get(pages::campaign_json))
        .route(
            "/campaigns/{id}/sequential.json",
            get(pages::campaign_sequential_json),
        )
        .route(
            "/campaigns/{id}/sequential/{k}/plot.svg",
            get(pages::campaign_sequential_plot),
        )
        .route("/campaigns/{id}/cancel", post(pages::cancel_campaign))
        .route("/parameter-sets", get(pages::parameter_sets))
        .route("/parameter-sets/{id}", get(pages::parameter_set))
        .route("/gap", get(pages::gap))
        .route("/measurements", get(pages::measurements))
        .route("/login", get(pages::login_form).post(pages::login))
        .route("/logout", post(pages::logout))
        .route("/static/live.js", get(static_js))
        .route("/static/dash.css", get(static_css))
        .layer(axum::middleware::map_response(security_headers))
        .with_state(web)
}

async fn security_headers(mut resp: Response) -> Response {
    let h = resp.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(
            "default-src 'none'; script-src 'self'; style-src 'self' 'unsafe-inline'; \
             img-src 'self' data:; connect-src 'self'; form-action 'self'; \
             frame-ancestors 'none'; base-uri 'none'",
        ),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("same-origin"),
    );
    resp
}

async fn static_js() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/javascript; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        include_str!("static/live.js"),
    )
        .into_response()
}

async fn static_css() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/css; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        include_str!("static/dash.css"),
    )
        .into_response()
}

/// A page's failure, answered as an HTML page (or a redirect to the login form).
#[derive(Debug, thiserror::Error)]
pub enum WebError {
    #[error("{0} not found")]
    NotFound(String),
    #[error("{0}")]
    BadRequest(String),
    /// Not logged in (tokens are on): go to the login form, then back to `next`.
    #[error("login required")]
    Login { next: String },
    #[error("{0}")]
    Forbidden(String),
    #[error("{0}")]
    Conflict(String),
    #[error("internal error")]
    Internal(String),
}

impl From<StoreError> for WebError {
    fn from(e: StoreError) -> Self {
        WebError::Internal(e.to_string())
    }
}

impl From<ApiError> for WebError {
    fn from(e: ApiError) -> Self {
        match e {
            ApiError::NotFound(what) => WebError::NotFound(what),
            ApiError::Conflict(m) => WebError::Conflict(m),
            ApiError::Unauthorized => WebError::Forbidden("missing or unknown token".into()),
            ApiError::Forbidden { have, need } => WebError::Forbidden(format!(
                "this token's role ({have}) cannot do this; needs {need}"
            )),
            ApiError::Internal(m) => WebError::Internal(m),
            other => WebError::BadRequest(other.to_string()),
        }
    }
}

impl IntoResponse for WebError {
    fn into_response(self) -> Response {
        let status = match &self {
            WebError::NotFound(_) => StatusCode::NOT_FOUND,
            WebError::BadRequest(_) => StatusCode::BAD_REQUEST,
            WebError::Login { next } => {
                let to = format!("/login?next={}", pages::urlencode(next));
                return Redirect::to(&to).into_response();
            }
            WebError::Forbidden(_) => StatusCode::FORBIDDEN,
            WebError::Conflict(_) => StatusCode::CONFLICT,
            WebError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        };
        let message = match &self {
            WebError::Internal(detail) => {
                let reference = uuid::Uuid::new_v4().simple().to_string();
                tracing::error!(reference = %reference, detail = %detail, "dashboard: internal error");
                format!("internal error (reference {reference})")
            }
            other => other.to_string(),
        };
        let html = templates::render(
            "error.html",
            minijinja::context! {
                title => status.as_str(), status => status.to_string(), message => message,
                since => 0, auth_on => false,
            },
        )
        .unwrap_or_else(|_| format!("{status}: {}", crate::plot::escape(&message)));
        (status, Html(html)).into_response()
    }
}

/// Who is looking: whether tokens are on, and the role of the presented token (`None`: no valid
/// token). With tokens off everybody may do everything, as on the API.
#[derive(Debug, Clone, Copy)]
pub struct Viewer {
    pub auth_on: bool,
    pub role: Option<Role>,
}

impl Viewer {
    pub async fn of(web: &Web, headers: &HeaderMap) -> Result<Viewer, WebError> {
        if !web.app.auth_enforced().await? {
            return Ok(Viewer {
                auth_on: false,
                role: Some(Role::Admin),
            });
        }
        // Pages take the session cookie for every method: their forms are CSRF-checked.
        let role = match (bearer(headers), cookie(headers, SESSION_COOKIE)) {
            (Some(t), _) => web.app.store().token_role(t).await?,
            (None, Some(session)) => web.app.store().session_role(session).await?,
            (None, None) => None,
        };
        Ok(Viewer {
            auth_on: true,
            role,
        })
    }

    /// `Ok` if the viewer may do what needs `need`; the login form if not logged in.
    pub fn require(&self, need: Role, here: &str) -> Result<(), WebError> {
        match self.role {
            None => Err(WebError::Login {
                next: here.to_string(),
            }),
            Some(r) if r < need => Err(WebError::Forbidden(format!(
                "this token's role ({}) cannot do this; needs {}",
                r.as_str(),
                need.as_str()
            ))),
            Some(_) => Ok(()),
        }
    }

    pub fn can(&self, need: Role) -> bool {
        self.role.is_some_and(|r| r >= need)
    }
}

/// The CSRF state of a request: the nonce (from the cookie, or new), the cookie to set when it
/// is new, and the login session the token is bound to.
pub struct Csrf {
    nonce: String,
    session: Option<String>,
    pub set_cookie: Option<HeaderValue>,
}

fn is_nonce(s: &str) -> bool {
    s.len() == 64 && s.bytes().all(|b| b.is_ascii_hexdigit())
}

impl Csrf {
    pub fn of(headers: &HeaderMap) -> Csrf {
        let session = cookie(headers, SESSION_COOKIE).map(str::to_string);
        match cookie(headers, CSRF_COOKIE).filter(|n| is_nonce(n)) {
            Some(n) => Csrf {
                nonce: n.to_string(),
                session,
                set_cookie: None,
            },
            None => Csrf::fresh(session),
        }
    }

    /// A new nonce (and its cookie) for `session`: drawn when a browser has none, and at login
    /// and logout, so that a token seen before the login is worth nothing after it.
    pub fn fresh(session: Option<String>) -> Csrf {
        let mut bytes = [0u8; 32];
        rand::rngs::OsRng.fill_bytes(&mut bytes);
        let nonce = hex::encode(bytes);
        let set_cookie = HeaderValue::from_str(&format!(
            "{CSRF_COOKIE}={nonce}; Path=/; HttpOnly; SameSite=Strict"
        ))
        .ok();
        Csrf {
            nonce,
            session,
            set_cookie,
        }
    }

    /// The token the forms of this page carry.
    pub fn token(&self, web: &Web) -> String {
        hex::encode(
            mac(web, &self.nonce, self.session.as_deref())
                .finalize()
                .into_bytes(),
        )
    }
}

/// The HMAC of the nonce and the login session (empty when logged out): a token is valid only
/// with its own nonce cookie *and* its own login.
fn mac(web: &Web, nonce: &str, session: Option<&str>) -> Hmac<Sha256> {
    // An HMAC accepts keys of any length; a 32-byte key cannot fail.
    let mut m = <Hmac<Sha256> as Mac>::new_from_slice(&web.csrf_key[..])
        .unwrap_or_else(|_| unreachable!("HMAC takes any key length"));
    m.update(nonce.as_bytes());
    m.update(b"\0");
    m.update(session.unwrap_or("").as_bytes());
    m
}

/// Check a submitted form's CSRF token against the request's nonce cookie and login session
/// (constant time), and that neither `Origin` nor `Sec-Fetch-Site` says another site.
pub fn check_csrf(web: &Web, headers: &HeaderMap, submitted: Option<&str>) -> Result<(), WebError> {
    let refuse = |why: &str| {
        WebError::Forbidden(format!(
            "refused: {why}. Reload the page and submit the form again."
        ))
    };
    if crate::api::guard::foreign_site(headers).is_some() {
        return Err(refuse("the form was posted from another site"));
    }
    let nonce = cookie(headers, CSRF_COOKIE)
        .filter(|n| is_nonce(n))
        .ok_or_else(|| refuse("no CSRF cookie"))?;
    let token = submitted
        .and_then(|t| hex::decode(t).ok())
        .ok_or_else(|| refuse("no CSRF token in the form"))?;
    mac(web, nonce, cookie(headers, SESSION_COOKIE))
        .verify_slice(&token)
        .map_err(|_| refuse("the form's CSRF token does not match"))
}
