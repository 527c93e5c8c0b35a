//! A small JSON Schema walker for VDA 5050 2.1.0's own schemas (tests/fixtures/vda5050/),
//! written here so that the tests check messages against the standard's text and not
//! against our own structs: `type` (one or a list; `integer` is a number without a
//! fraction), `enum`, `required`, `properties`, `additionalProperties`, `items`,
//! `minimum`/`maximum`, `format: date-time` (RFC 3339) and local `$ref`s
//! (`#/definitions/…`). It is stricter than the schemas in one way, on purpose: a field
//! that `properties` does not define is a violation unless `additionalProperties`
//! allows it (VDA 5050's schemas leave it unset, and a field the standard does not
//! define is one a robot may reject). A keyword it does not know is a violation too,
//! so that nothing passes unchecked; annotations (`title`, `description`, `examples`,
//! `unit`, `subtopic`, `$schema`) are skipped.
//!
//! For the incoming messages as well (state, connection, factsheet): load their schema
//! with [`load`] and call [`violations`].

use serde_json::Value;

/// Keywords that say nothing about validity.
const ANNOTATIONS: &[&str] = &[
    "$schema",
    "title",
    "description",
    "examples",
    "unit",
    "subtopic",
    "definitions",
];

/// The schema `name` (`instantActions`, `order`, …) of tests/fixtures/vda5050/.
pub fn load(name: &str) -> Value {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/vda5050")
        .join(format!("{name}.schema"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path:?}: {e}"))
}

/// Every way `value` breaks `schema`, each as `path: what`; empty when it is valid.
pub fn violations(schema: &Value, value: &Value) -> Vec<String> {
    let mut out = Vec::new();
    walk(schema, schema, value, "$", &mut out);
    out
}

/// The sub-schema at JSON pointer `pointer` of `schema` (for one field's schema, such
/// as an order edge's `maxSpeed`).
pub fn at<'a>(schema: &'a Value, pointer: &str) -> &'a Value {
    schema
        .pointer(pointer)
        .unwrap_or_else(|| panic!("the schema has nothing at {pointer}"))
}

fn type_name(value: &Value) -> &'static str {
    match value {
        Value::Null => "null",
        Value::Bool(_) => "boolean",
        Value::Number(_) => "number",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "object",
    }
}

/// Whether `value` is of JSON Schema type `name`.
fn is_type(value: &Value, name: &str) -> bool {
    match name {
        "integer" => value.as_f64().is_some_and(|x| x.fract() == 0.0),
        "number" => value.is_number(),
        other => type_name(value) == other,
    }
}

fn walk(root: &Value, schema: &Value, value: &Value, path: &str, out: &mut Vec<String>) {
    let Some(schema) = schema.as_object() else {
        out.push(format!("{path}: the schema here is not an object"));
        return;
    };
    for (keyword, rule) in schema {
        match keyword.as_str() {
            k if ANNOTATIONS.contains(&k) => {}
            "$ref" => match rule.as_str().and_then(|r| r.strip_prefix('#')) {
                Some(pointer) => match root.pointer(pointer) {
                    Some(target) => walk(root, target, value, path, out),
                    None => out.push(format!("{path}: $ref {rule} resolves to nothing")),
                },
                None => out.push(format!("{path}: $ref {rule} is not local")),
            },
            "type" => {
                let names: Vec<&str> = match rule {
                    Value::String(s) => vec![s.as_str()],
                    Value::Array(list) => list.iter().filter_map(Value::as_str).collect(),
                    _ => vec![],
                };
                if !names.iter().any(|n| is_type(value, n)) {
                    out.push(format!(
                        "{path}: a {} where the schema wants {}",
                        type_name(value),
                        names.join(" or ")
                    ));
                }
            }
            "enum" => {
                let allowed = rule.as_array().map(Vec::as_slice).unwrap_or(&[]);
                if !allowed.contains(value) {
                    out.push(format!("{path}: {value} is not one of {rule}"));
                }
            }
            "minimum" | "maximum" => {
                if let (Some(x), Some(bound)) = (value.as_f64(), rule.as_f64()) {
                    let ok = if keyword == "minimum" {
                        x >= bound
                    } else {
                        x <= bound
                    };
                    if !ok {
                        out.push(format!("{path}: {x} is beyond its {keyword} {bound}"));
                    }
                }
            }
            "format" => {
                if let (Some("date-time"), Some(text)) = (rule.as_str(), value.as_str()) {
                    if chrono::DateTime::parse_from_rfc3339(text).is_err() {
                        out.push(format!("{path}: {text:?} is not an RFC 3339 date-time"));
                    }
                }
            }
            "required" => {
                if let Some(object) = value.as_object() {
                    for field in rule.as_array().into_iter().flatten() {
                        let field = field.as_str().unwrap_or_default();
                        if !object.contains_key(field) {
                            out.push(format!("{path}: the required field {field} is missing"));
                        }
                    }
                }
            }
            "properties" | "additionalProperties" => {
                if let Some(object) = value.as_object() {
                    if keyword == "properties" || !schema.contains_key("properties") {
                        fields(root, schema, object, path, out);
                    }
                }
            }
            "items" => {
                for (i, item) in value.as_array().into_iter().flatten().enumerate() {
                    walk(root, rule, item, &format!("{path}[{i}]"), out);
                }
            }
            other => out.push(format!("{path}: the checker does not know keyword {other}")),
        }
    }
}

/// An object's fields against `properties`, the others against `additionalProperties`
/// (absent: not allowed).
fn fields(
    root: &Value,
    schema: &serde_json::Map<String, Value>,
    object: &serde_json::Map<String, Value>,
    path: &str,
    out: &mut Vec<String>,
) {
    let properties = schema.get("properties").and_then(Value::as_object);
    for (field, value) in object {
        let at = format!("{path}.{field}");
        match (
            properties.and_then(|p| p.get(field)),
            schema.get("additionalProperties"),
        ) {
            (Some(sub), _) => walk(root, sub, value, &at, out),
            (None, Some(Value::Bool(true))) => {}
            (None, Some(sub @ Value::Object(_))) => walk(root, sub, value, &at, out),
            (None, _) => out.push(format!("{at}: a field the schema does not define")),
        }
    }
}
