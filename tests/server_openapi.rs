//! `api/openapi.yaml` against the router: the spec's paths and methods must be exactly the
//! router's routes (checked on the route table and by calling every route of a real server: a
//! documented route must not fall through to the 404 fallback or answer 405), every `$ref` must
//! resolve, and every operation must document its status codes.

mod server_common;

use std::collections::BTreeSet;

use serde_json::Value;
use server_common::TestServer;

const METHODS: [&str; 8] = [
    "get", "put", "post", "delete", "patch", "head", "options", "trace",
];

fn spec() -> Value {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml"))
        .expect("api/openapi.yaml");
    let yaml: serde_yaml::Value = serde_yaml::from_str(&text).expect("api/openapi.yaml is YAML");
    serde_json::to_value(yaml).expect("YAML → JSON")
}

fn spec_routes(spec: &Value) -> BTreeSet<(String, String)> {
    let mut out = BTreeSet::new();
    for (path, item) in spec["paths"].as_object().expect("paths") {
        for (k, _) in item.as_object().expect("path item") {
            if METHODS.contains(&k.as_str()) {
                out.insert((k.to_uppercase(), path.clone()));
            }
        }
    }
    out
}

fn collect_refs(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, child) in m {
                if k == "$ref" {
                    out.push(child.as_str().expect("$ref is a string").to_string());
                } else {
                    collect_refs(child, out);
                }
            }
        }
        Value::Array(a) => a.iter().for_each(|c| collect_refs(c, out)),
        _ => {}
    }
}

#[test]
fn spec_paths_and_methods_equal_the_route_table() {
    let spec = spec();
    assert_eq!(spec["openapi"].as_str().unwrap_or(""), "3.1.0");
    let documented = spec_routes(&spec);
    let routed: BTreeSet<(String, String)> = demcal::api::ROUTES
        .iter()
        .map(|(m, p)| (m.to_string(), p.to_string()))
        .collect();
    let missing: Vec<_> = routed.difference(&documented).collect();
    let extra: Vec<_> = documented.difference(&routed).collect();
    assert!(
        missing.is_empty(),
        "routes without an OpenAPI operation: {missing:?}"
    );
    assert!(
        extra.is_empty(),
        "OpenAPI operations the router does not serve: {extra:?}"
    );
    assert_eq!(
        routed.len(),
        demcal::api::ROUTES.len(),
        "the route table lists a route twice"
    );
}

#[test]
fn every_ref_resolves_and_every_operation_documents_its_answers() {
    let spec = spec();
    let mut refs = Vec::new();
    collect_refs(&spec, &mut refs);
    assert!(refs.len() > 50, "only {} $refs", refs.len());
    for r in &refs {
        let pointer = r
            .strip_prefix('#')
            .unwrap_or_else(|| panic!("external $ref {r}"));
        assert!(spec.pointer(pointer).is_some(), "dangling $ref {r}");
    }
    let mut ids = BTreeSet::new();
    for (path, item) in spec["paths"].as_object().unwrap() {
        // Path parameters: every {name} of the path is declared (on the path or the operation).
        let names: Vec<&str> = path
            .split('{')
            .skip(1)
            .filter_map(|s| s.split('}').next())
            .collect();
        for (method, op) in item
            .as_object()
            .unwrap()
            .iter()
            .filter(|(k, _)| METHODS.contains(&k.as_str()))
        {
            let id = op["operationId"]
                .as_str()
                .unwrap_or_else(|| panic!("{method} {path}: no operationId"));
            assert!(ids.insert(id.to_string()), "operationId {id} used twice");
            let responses = op["responses"]
                .as_object()
                .unwrap_or_else(|| panic!("{method} {path}: no responses"));
            assert!(
                responses.keys().any(|c| c.starts_with('2')),
                "{method} {path}: no 2xx response"
            );
            if path.starts_with("/api/") {
                assert!(
                    responses.contains_key("401"),
                    "{method} {path}: bearer auth applies, 401 undocumented"
                );
            }
            if *method == "post" {
                assert!(op["requestBody"].is_object(), "POST {path}: no requestBody");
                assert!(
                    responses.contains_key("422"),
                    "POST {path}: 422 undocumented"
                );
            }
            let mut declared = Vec::new();
            for p in item["parameters"]
                .as_array()
                .into_iter()
                .flatten()
                .chain(op["parameters"].as_array().into_iter().flatten())
            {
                let p = match p.get("$ref").and_then(Value::as_str) {
                    Some(r) => spec.pointer(&r[1..]).unwrap().clone(),
                    None => p.clone(),
                };
                if p["in"] == "path" {
                    declared.push(p["name"].as_str().unwrap().to_string());
                }
            }
            for n in &names {
                assert!(
                    declared.iter().any(|d| d == n),
                    "{method} {path}: path parameter {n} undeclared"
                );
            }
        }
    }
}

/// Every documented operation reaches a handler of the real router (not the 404 fallback and not
/// 405), and an undocumented method on a documented path gets 405.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_documented_operation_is_served() {
    let s = TestServer::start().await;
    for (method, path) in spec_routes(&spec()) {
        let concrete = path.replace("{id}", "1");
        let m = reqwest::Method::from_bytes(method.as_bytes()).unwrap();
        let mut req = s.client.request(m, s.url(&concrete));
        if method == "POST" {
            req = req.header("content-type", "application/json").body("{}");
        }
        let resp = req.send().await.unwrap();
        let code = resp.status().as_u16();
        // The event feed's body never ends; its status and content type are the answer.
        let streaming = resp
            .headers()
            .get("content-type")
            .is_some_and(|v| v.as_bytes().starts_with(b"text/event-stream"));
        let body: Value = if streaming {
            Value::Null
        } else {
            resp.json().await.unwrap_or(Value::Null)
        };
        assert_ne!(code, 405, "{method} {path} answered 405");
        let fell_through = code == 404
            && body["error"]["message"]
                .as_str()
                .is_some_and(|m| m.starts_with("route "));
        assert!(
            !fell_through,
            "{method} {path} reached the fallback: {body}"
        );
    }
    let resp = s.client.patch(s.url("/api/v1/jobs")).send().await.unwrap();
    assert_eq!(
        resp.status().as_u16(),
        405,
        "PATCH is not documented for /api/v1/jobs"
    );
    s.stop().await;
}
