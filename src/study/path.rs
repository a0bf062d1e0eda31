//! Setting a field of a JSON document by dot path (`planner.k_t`, `waypoints.2.0`).

use serde_json::{Map, Value};

/// Sets the field at `path` of `doc` to `value`. Objects on the way are created when
/// missing (`sim.noise.seed` in a document without `sim`); an array element must exist.
/// The error says which segment of the path does not exist.
pub fn set_path(doc: &mut Value, path: &str, value: Value) -> Result<(), String> {
    if path.is_empty() {
        return Err("the path is empty".to_string());
    }
    let segments: Vec<&str> = path.split('.').collect();
    let mut here = doc;
    for (k, seg) in segments.iter().enumerate() {
        let last = k + 1 == segments.len();
        if seg.is_empty() {
            return Err(format!("{path:?} has an empty segment"));
        }
        if here.is_null() {
            *here = Value::Object(Map::new());
        }
        here = match here {
            Value::Object(m) => {
                if last {
                    m.insert((*seg).to_string(), value);
                    return Ok(());
                }
                m.entry((*seg).to_string()).or_insert(Value::Null)
            }
            Value::Array(a) => {
                let i: usize = seg
                    .parse()
                    .map_err(|_| format!("{seg:?} in {path:?} is not an index of an array"))?;
                let n = a.len();
                let slot = a.get_mut(i).ok_or_else(|| {
                    format!("index {i} in {path:?} is beyond the array's {n} elements")
                })?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => {
                return Err(format!(
                    "{:?} in {path:?} is not an object or an array",
                    segments[..k].join(".")
                ));
            }
        };
    }
    Err(format!("{path:?} names nothing"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn paths_set_fields_elements_and_create_objects() {
        let mut d = json!({"waypoints": [[0, 0, 0], [1, 0, 0]], "planner": {"k_t": 0.6}});
        set_path(&mut d, "planner.k_t", json!(1.2)).unwrap();
        set_path(&mut d, "waypoints.1.0", json!(2.5)).unwrap();
        set_path(&mut d, "sim.noise.seed", json!(7)).unwrap();
        assert_eq!(
            d,
            json!({"waypoints": [[0, 0, 0], [2.5, 0, 0]], "planner": {"k_t": 1.2},
                   "sim": {"noise": {"seed": 7}}})
        );
        assert!(
            set_path(&mut d, "waypoints.5.0", json!(1))
                .unwrap_err()
                .contains("beyond")
        );
        assert!(set_path(&mut d, "planner.k_t.x", json!(1)).is_err());
        assert!(set_path(&mut d, "waypoints.x", json!(1)).is_err());
        assert!(set_path(&mut d, "", json!(1)).is_err());
    }
}
