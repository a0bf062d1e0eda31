//! The OpenAPI probe engine: walks a request schema of the committed document and makes,
//! for every range, length and enum it states, a value just inside and one just outside,
//! placed at its path in a valid base document. `http_api.rs` feeds the documents to the
//! server's own parsing and validation to check that the two agree.

use serde_json::{Value, json};

/// One way into a request document: an object key, every element of an array (`len` of
/// them), or one position of a tuple such as a waypoint row (the others 0).
#[derive(Clone, Debug)]
pub enum Seg {
    Key(String),
    Each(usize),
    At(usize, usize),
}

/// A value to put at a path, and whether the document says it is allowed.
#[derive(Debug)]
pub struct Probe {
    /// Where the value goes.
    pub path: Vec<Seg>,
    /// JSON text of the value (text, so integers past u64 can be written).
    pub value: String,
    /// Whether the schema allows it.
    pub allowed: bool,
}

pub fn field_name(path: &[Seg]) -> String {
    let mut out = String::new();
    for s in path {
        match s {
            Seg::Key(k) if out.is_empty() => out.push_str(k),
            Seg::Key(k) => {
                out.push('.');
                out.push_str(k);
            }
            Seg::Each(_) => out.push_str("[0]"),
            Seg::At(j, _) => out.push_str(&format!("[{j}]")),
        }
    }
    out
}

/// The schema behind `$ref`s and behind `oneOf: [schema, {"type": "null"}]`.
fn resolve<'a>(spec: &'a Value, mut s: &'a Value) -> &'a Value {
    loop {
        if let Some(r) = s["$ref"].as_str() {
            let name = r.trim_start_matches("#/components/schemas/");
            s = &spec["components"]["schemas"][name];
        } else if let Some(alts) = s["oneOf"].as_array() {
            let mut not_null = alts.iter().filter(|a| a["type"] != "null");
            match (not_null.next(), not_null.next()) {
                (Some(a), None) => s = a,
                _ => return s,
            }
        } else {
            return s;
        }
    }
}

/// Whether the number schema `s` (an enum, or bounds) allows `v`.
fn number_allows(s: &Value, v: f64) -> bool {
    if s.get("type").is_some() && !has_type(s, "number") && !has_type(s, "integer") {
        return false;
    }
    if let Some(values) = s["enum"].as_array() {
        return values.iter().any(|x| x.as_f64() == Some(v));
    }
    s["minimum"].as_f64().is_none_or(|lo| v >= lo)
        && s["exclusiveMinimum"].as_f64().is_none_or(|lo| v > lo)
        && s["maximum"].as_f64().is_none_or(|hi| v <= hi)
}

fn has_type(s: &Value, t: &str) -> bool {
    s["type"] == t
        || s["type"]
            .as_array()
            .is_some_and(|a| a.iter().any(|x| x == t))
}

fn number_text(v: f64) -> String {
    format!("{v:?}")
}

/// Probes for every range, length and enum that the document states under `s`.
pub fn probes(spec: &Value, s: &Value, path: Vec<Seg>, out: &mut Vec<Probe>) {
    let s = resolve(spec, s);
    let probe = |out: &mut Vec<Probe>, value: String, allowed: bool| {
        out.push(Probe {
            path: path.clone(),
            value,
            allowed,
        })
    };
    if let Some(alts) = s["oneOf"].as_array().or(s["anyOf"].as_array()) {
        // a union of number schemas: each alternative's edges, judged against all of them
        for alt in alts.iter().map(|a| resolve(spec, a)) {
            let edges = alt["enum"].as_array().into_iter().flatten().chain(
                ["minimum", "exclusiveMinimum", "maximum"]
                    .iter()
                    .map(|k| &alt[*k]),
            );
            for edge in edges.filter_map(Value::as_f64) {
                for v in [edge.next_down(), edge, edge.next_up()] {
                    let allowed = alts.iter().any(|a| number_allows(resolve(spec, a), v));
                    probe(out, number_text(v), allowed);
                }
            }
        }
        return;
    }
    if let Some(values) = s["enum"].as_array() {
        for v in values {
            probe(out, v.to_string(), true);
        }
        if has_type(s, "integer") {
            let listed: Vec<i64> = values.iter().filter_map(Value::as_i64).collect();
            let (lo, hi) = (
                listed.iter().min().unwrap_or(&0),
                listed.iter().max().unwrap_or(&0),
            );
            for v in lo - 2..=hi + 2 {
                if !listed.contains(&v) {
                    probe(out, v.to_string(), false);
                }
            }
        } else {
            probe(out, "\"no-such-value\"".to_string(), false);
        }
        return;
    }
    if has_type(s, "object") {
        for (k, sub) in s["properties"].as_object().into_iter().flatten() {
            let mut p = path.clone();
            p.push(Seg::Key(k.clone()));
            probes(spec, sub, p, out);
        }
        return;
    }
    if has_type(s, "array") {
        let min = s["minItems"].as_u64().map(|n| n as usize);
        let max = s["maxItems"].as_u64().map(|n| n as usize);
        let len = min.unwrap_or(1);
        if let Some(prefix) = s["prefixItems"].as_array() {
            for (j, item) in prefix.iter().enumerate() {
                let mut p = path.clone();
                p.push(Seg::At(j, len.max(j + 1)));
                probes(spec, item, p, out);
            }
        } else {
            let mut p = path.clone();
            p.push(Seg::Each(len));
            probes(spec, &s["items"], p, out);
        }
        // lengths: an array of valid elements (zeros, or the elements' smallest value)
        let element = if s["prefixItems"].is_array() {
            "0".to_string()
        } else {
            valid(spec, &s["items"])
        };
        let array = |n: usize| format!("[{}]", vec![element.clone(); n].join(","));
        if let Some(n) = min {
            probe(out, array(n), true);
            if n > 0 {
                probe(out, array(n - 1), false);
            }
        }
        if let Some(n) = max {
            probe(out, array(n), true);
            probe(out, array(n + 1), false);
        }
        return;
    }
    if has_type(s, "integer") {
        let lo = s["minimum"].as_u64();
        let hi = s["maximum"].as_u64();
        if let Some(lo) = lo {
            probe(out, lo.to_string(), true);
            probe(out, (i128::from(lo) - 1).to_string(), false);
        }
        if let Some(hi) = hi {
            probe(out, hi.to_string(), true);
            probe(out, (u128::from(hi) + 1).to_string(), false);
        }
        return;
    }
    if has_type(s, "number") {
        if let Some(lo) = s["minimum"].as_f64() {
            probe(out, number_text(lo), true);
            probe(out, number_text(lo.next_down()), false);
        }
        if let Some(lo) = s["exclusiveMinimum"].as_f64() {
            probe(out, number_text(lo), false);
            probe(out, number_text(lo.next_up()), true);
        }
        if let Some(hi) = s["maximum"].as_f64() {
            probe(out, number_text(hi), true);
            probe(out, number_text(hi.next_up()), false);
        }
    }
}

/// A valid value of the schema `s`, as JSON text: zeros, arrays as short as allowed, numbers
/// at their lowest allowed value.
fn valid(spec: &Value, s: &Value) -> String {
    let s = resolve(spec, s);
    if has_type(s, "array") {
        let n = s["minItems"].as_u64().unwrap_or(1) as usize;
        let element = if s["prefixItems"].is_array() {
            "0".to_string()
        } else {
            valid(spec, &s["items"])
        };
        return format!("[{}]", vec![element; n].join(","));
    }
    if has_type(s, "object") {
        let required = s["required"].as_array().cloned().unwrap_or_default();
        let fields: Vec<String> = required
            .iter()
            .filter_map(Value::as_str)
            .map(|k| format!("{}:{}", json!(k), valid(spec, &s["properties"][k])))
            .collect();
        return format!("{{{}}}", fields.join(","));
    }
    if has_type(s, "string") {
        let n = s["minLength"].as_u64().unwrap_or(1).max(1) as usize;
        return serde_json::to_string(&"a".repeat(n)).unwrap_or_default();
    }
    let lo = s["minimum"].as_f64().or(s["maximum"].as_f64());
    number_text(lo.unwrap_or(0.0))
}

/// `base` with the probe's value at its path, as JSON text.
pub fn document(base: &Value, probe: &Probe) -> String {
    const MARK: &str = "\"@@probe@@\"";
    fn build(path: &[Seg], inner: &Value, at: Option<&Value>) -> Value {
        let Some((first, rest)) = path.split_first() else {
            return inner.clone();
        };
        match first {
            // inside what the base already has there, so that the probed value sits in
            // an otherwise whole object
            Seg::Key(k) => {
                let mut obj = at.and_then(Value::as_object).cloned().unwrap_or_default();
                obj.insert(k.clone(), build(rest, inner, at.and_then(|a| a.get(k))));
                Value::Object(obj)
            }
            Seg::Each(n) => Value::Array(
                (0..*n)
                    .map(|i| build(rest, inner, at.and_then(|a| a.get(i))))
                    .collect(),
            ),
            Seg::At(j, n) => Value::Array(
                (0..*n)
                    .map(|i| {
                        let here = at.and_then(|a| a.get(i));
                        if i == *j {
                            build(rest, inner, here)
                        } else {
                            here.cloned().unwrap_or(json!(0))
                        }
                    })
                    .collect(),
            ),
        }
    }
    let marked = build(&probe.path, &Value::String("@@probe@@".into()), Some(base));
    marked.to_string().replace(MARK, &probe.value)
}
