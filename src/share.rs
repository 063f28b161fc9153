//! The design as a shareable URL fragment (`#design=…`): system (a plant
//! file's whole description: its formulas and parameters), design and
//! the training choices that make a run reproducible (points, seed, rate);
//! and a guided lesson as one (`#lesson=N`, see `lessons`).

use serde::{Deserialize, Serialize};

use nidapbc_core::design::Design;
use nidapbc_core::limits;
use nidapbc_core::plant::System;

use super::lessons::LESSONS;
use super::state::{default_initial_state, same_plant_kind, Settings};

/// Whether every matrix in `value` (nalgebra writes `[entries, rows,
/// columns]`) has as many entries as rows × columns. Checked before
/// nalgebra reads it: its reader multiplies the two sizes unchecked, which
/// overflows (a panic in debug builds) for a link that claims huge ones.
fn matrix_sizes_fit(value: &serde_json::Value) -> bool {
    use serde_json::Value;
    match value {
        Value::Array(items) => {
            if let [Value::Array(entries), rows, cols] = items.as_slice() {
                if let (Some(rows), Some(cols)) = (rows.as_u64(), cols.as_u64()) {
                    let fits = rows
                        .checked_mul(cols)
                        .is_some_and(|count| count == entries.len() as u64);
                    if !fits {
                        return false;
                    }
                }
            }
            items.iter().all(matrix_sizes_fit)
        }
        Value::Object(fields) => fields.values().all(matrix_sizes_fit),
        _ => true,
    }
}

/// What a shared link carries.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SharedDesign {
    pub system: System,
    pub design: Design,
    pub points: usize,
    pub seed: u64,
    pub learning_rate: f64,
}

const PREFIX: &str = "design=";

impl SharedDesign {
    pub fn from_settings(settings: &Settings) -> Self {
        Self {
            system: settings.system.clone(),
            design: settings.design.clone(),
            points: settings.config.points,
            seed: settings.config.seed,
            learning_rate: settings.config.adam.learning_rate,
        }
    }

    /// Writes these choices into `settings` (other settings unchanged).
    pub fn apply_to(&self, settings: &mut Settings) {
        if !same_plant_kind(&self.system, &settings.system) {
            *settings = Settings {
                running: settings.running,
                ..Settings::for_system(self.system.clone())
            };
        }
        settings.system = self.system.clone();
        settings.design = self.design.clone();
        // Within the explorer's own range and the memory budget of the
        // settings' network (nidapbc_core::limits).
        let cap = limits::max_points_for(
            self.system.dof(),
            &settings.config.net.hidden,
            settings.config.schedule.lbfgs_memory,
        )
        .clamp(16, 8192);
        settings.config.points = self.points.clamp(16, cap);
        settings.config.seed = self.seed;
        settings.config.adam.learning_rate = self.learning_rate;
        settings.initial_state = default_initial_state(&self.design);
    }

    /// The URL fragment, without the leading `#`.
    pub fn to_fragment(&self) -> String {
        let json = serde_json::to_string(self).unwrap_or_default();
        format!("{PREFIX}{}", percent_encode(&json))
    }

    /// Parses a fragment (with or without `#`); `Ok(None)` if it carries no
    /// design, `Err` with a message if it does but is broken.
    pub fn from_fragment(fragment: &str) -> Result<Option<Self>, String> {
        let fragment = fragment.trim_start_matches('#');
        let Some(encoded) = fragment.strip_prefix(PREFIX) else {
            return Ok(None);
        };
        let json =
            percent_decode(encoded).ok_or("the shared link is not valid percent-encoding")?;
        let value: serde_json::Value = serde_json::from_str(&json)
            .map_err(|e| format!("the shared link does not hold a design: {e}"))?;
        if !matrix_sizes_fit(&value) {
            return Err(
                "the shared link is broken: a matrix's size does not match its entries".into(),
            );
        }
        let shared: SharedDesign = serde_json::from_value(value)
            .map_err(|e| format!("the shared link does not hold a design: {e}"))?;
        if shared.design.dof() != shared.system.dof() {
            return Err("the shared design does not fit its system".into());
        }
        shared.check_sizes()?;
        Ok(Some(shared))
    }

    /// Sizes and numbers a link may carry: every matrix and vector the
    /// system's size, finite; points and rate within the limits. (Feasibility
    /// is left to the explorer, which shows a design's errors.)
    fn check_sizes(&self) -> Result<(), String> {
        let broken = |what: String| format!("the shared link is broken: {what}");
        self.system
            .validate()
            .map_err(|e| broken(format!("system: {e}")))?;
        let n = self.system.dof();
        let d = &self.design;
        for (name, m) in [
            ("j1", &d.j1),
            ("j2", &d.j2),
            ("g_d", &d.g_d),
            ("k_v", &d.k_v),
        ] {
            if m.nrows() != n || m.ncols() != n || m.iter().any(|v| !v.is_finite()) {
                return Err(broken(format!("{name} must be a finite {n}×{n} matrix")));
            }
        }
        let vectors = [
            ("q_star", &d.q_star),
            ("q_min", &d.domain.q_min),
            ("q_max", &d.domain.q_max),
            ("p_min", &d.domain.p_min),
            ("p_max", &d.domain.p_max),
        ];
        for (name, v) in vectors {
            if v.len() != n || v.iter().any(|x| !x.is_finite()) {
                return Err(broken(format!("{name} must be {n} finite numbers")));
            }
        }
        if !(d.c.is_finite() && d.lambda.is_finite()) {
            return Err(broken("c and lambda must be finite".into()));
        }
        limits::check_points(self.points).map_err(|e| broken(e.to_string()))?;
        if !(self.learning_rate.is_finite()
            && self.learning_rate > 0.0
            && self.learning_rate <= 1.0)
        {
            return Err(broken(format!(
                "learning_rate = {} must be in (0, 1]",
                self.learning_rate
            )));
        }
        Ok(())
    }
}

/// `design` with the keys of `json` (a JSON object) applied: the keys of
/// the shared link's design (`j1`, `j2`, `c`, `lambda`, `g_d`, `k_v`,
/// `q_star`, `rate`, …), each in the link's form or, for the matrices, a
/// number (`diag`), a list (the diagonal) or rows; `q_star` a number (every
/// joint) or a list; `rate` a number or `null` (off). What the page's
/// `set_design(json)` takes; an unknown key or a wrong form is an error.
pub fn design_with(design: &Design, json: &str) -> Result<Design, String> {
    use serde_json::Value;
    let value: Value = serde_json::from_str(json).map_err(|e| format!("not JSON: {e}"))?;
    let Value::Object(fields) = value else {
        return Err("a design change is a JSON object, e.g. {\"j1\": 0.8}".into());
    };
    let n = design.dof();
    let mut out = serde_json::to_value(design).map_err(|e| e.to_string())?;
    for (key, given) in fields {
        if !out
            .get(&key)
            .is_some_and(|_| key != "comp_points" && key != "lyap_points")
        {
            return Err(format!(
                "'{key}' is not a design key (j1, j2, c, lambda, g_d, k_v, q_star, rate, domain)"
            ));
        }
        let matrix = |v: &Value| -> Result<Option<Value>, String> {
            let diag = |d: Vec<f64>| {
                let m = nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_vec(d));
                serde_json::to_value(m).map_err(|e| e.to_string())
            };
            match v {
                Value::Number(x) => x.as_f64().map(|x| diag(vec![x; n])).transpose(),
                Value::Array(items) if items.iter().all(Value::is_number) && items.len() == n => {
                    let d: Vec<f64> = items.iter().filter_map(Value::as_f64).collect();
                    diag(d).map(Some)
                }
                Value::Array(rows) if rows.len() == n && rows.iter().all(Value::is_array) => {
                    let rows: Vec<Vec<f64>> = rows
                        .iter()
                        .map(|r| {
                            r.as_array()
                                .map_or(vec![], |r| r.iter().filter_map(Value::as_f64).collect())
                        })
                        .collect();
                    if rows.iter().any(|r| r.len() != n) {
                        return Err(format!("rows of {n} numbers each"));
                    }
                    let m = nalgebra::DMatrix::from_fn(n, n, |i, j| rows[i][j]);
                    serde_json::to_value(m).map(Some).map_err(|e| e.to_string())
                }
                _ => Ok(None),
            }
        };
        let converted = match key.as_str() {
            "j1" | "j2" | "g_d" | "k_v" => match matrix(&given)? {
                Some(m) => m,
                // The link's own form.
                None => given,
            },
            "q_star" => match &given {
                Value::Number(x) => serde_json::json!(vec![x.as_f64().unwrap_or(f64::NAN); n]),
                _ => given,
            },
            _ => given,
        };
        out[&key] = converted;
    }
    if !matrix_sizes_fit(&out) {
        return Err("a matrix's size does not match its entries".into());
    }
    let changed: Design = serde_json::from_value(out).map_err(|e| format!("the design: {e}"))?;
    for (name, m) in [
        ("j1", &changed.j1),
        ("j2", &changed.j2),
        ("g_d", &changed.g_d),
        ("k_v", &changed.k_v),
    ] {
        if m.nrows() != n || m.ncols() != n || m.iter().any(|v| !v.is_finite()) {
            return Err(format!("{name} must be a finite {n}×{n} matrix"));
        }
    }
    if changed.q_star.len() != n || changed.q_star.iter().any(|v| !v.is_finite()) {
        return Err(format!("q_star must be {n} finite numbers"));
    }
    Ok(changed)
}

const LESSON_PREFIX: &str = "lesson=";

/// The link to lesson `index` (from 0), without the leading `#`: `lesson=N`
/// with N counted from 1, as the lessons window numbers them.
pub fn lesson_fragment(index: usize) -> String {
    format!("{LESSON_PREFIX}{}", index + 1)
}

/// The lesson a fragment (with or without `#`) names, as an index from 0;
/// `Ok(None)` if it names none, `Err` with a message if its number is not a
/// lesson.
pub fn lesson_from_fragment(fragment: &str) -> Result<Option<usize>, String> {
    let fragment = fragment.trim_start_matches('#');
    let Some(number) = fragment.strip_prefix(LESSON_PREFIX) else {
        return Ok(None);
    };
    let count = LESSONS.len();
    match number.parse::<usize>() {
        Ok(n) if (1..=count).contains(&n) => Ok(Some(n - 1)),
        _ => Err(format!(
            "the link names lesson '{number}', but the lessons are numbered 1 to {count}"
        )),
    }
}

fn percent_encode(text: &str) -> String {
    let mut out = String::with_capacity(text.len() * 3);
    for byte in text.bytes() {
        if byte.is_ascii_alphanumeric() || b"-_.~".contains(&byte) {
            out.push(byte as char);
        } else {
            out.push_str(&format!("%{byte:02X}"));
        }
    }
    out
}

fn percent_decode(text: &str) -> Option<String> {
    let bytes = text.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            let hex = text.get(i + 1..i + 3)?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    String::from_utf8(out).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_partial_design_takes_the_links_keys_and_short_forms() {
        let design = Settings::for_system(System::double_pendulum()).design;
        let changed = design_with(&design, r#"{"j1": 0.8}"#).expect("a number is diag");
        assert_eq!(
            changed.j1,
            nalgebra::DMatrix::identity(2, 2) * 0.8,
            "j1 = diag(0.8)"
        );
        assert_eq!(changed.c, design.c, "what is not given stays");
        let changed = design_with(
            &design,
            r#"{"c": 0.3, "lambda": 0.5, "j1": [[1, 0.1], [0, 1]]}"#,
        )
        .expect("rows");
        assert_eq!((changed.c, changed.lambda), (0.3, 0.5), "c and λ");
        assert_eq!(changed.j1[(0, 1)], 0.1, "rows are rows");
        let link_form = serde_json::to_value(&changed.j1).expect("a matrix");
        let again =
            design_with(&design, &format!(r#"{{"j1": {link_form}}}"#)).expect("the link's form");
        assert_eq!(again.j1, changed.j1, "the link's own form reads too");
        let error = design_with(&design, r#"{"jay": 1}"#).expect_err("unknown key");
        assert!(error.contains("'jay'"), "the key is named: {error}");
        let error = design_with(&design, r#"{"j1": [1, 2, 3]}"#).expect_err("wrong size");
        assert!(error.contains("j1") || error.contains("design"), "{error}");
        assert!(
            design_with(&design, "[1]").is_err(),
            "an object is asked for"
        );
    }

    #[test]
    fn fragment_round_trips() {
        let mut settings = Settings::for_system(System::double_pendulum());
        settings.design.c = 0.15;
        settings.config.seed = 7;
        let shared = SharedDesign::from_settings(&settings);
        let fragment = shared.to_fragment();
        let back = SharedDesign::from_fragment(&format!("#{fragment}"));
        assert_eq!(back, Ok(Some(shared)));
    }

    /// A plant typed in the editor travels in the link: its formulas and
    /// parameters, and the link's plant applies with its own q* and Ω.
    #[test]
    fn a_plant_file_travels_in_the_link() {
        let text = include_str!("../plants/triple_pendulum.toml").replace("m3 = 1.0", "m3 = 0.5");
        let plant = nidapbc_core::plant_file::FilePlant::from_toml(&text).expect("valid");
        let system = System::from_file(plant).expect("fully actuated");
        let settings = Settings::for_system(system.clone());
        let shared = SharedDesign::from_settings(&settings);
        let back = SharedDesign::from_fragment(&shared.to_fragment())
            .expect("reads")
            .expect("a design");
        assert_eq!(back.system, system, "the same plant, m3 = 0.5 included");
        let mut target = Settings::for_system(System::pendulum());
        back.apply_to(&mut target);
        assert_eq!(target.system, system, "applied");
        assert_eq!(target.design.dof(), 3, "with its three coordinates");
        assert_eq!(target.initial_state.len(), 6, "and a state of six");
        // A broken formula in a link is refused with the key named.
        let fragment = shared.to_fragment().replace("m3%2Al3%5E2", "m3%2Al3%5E");
        let error = SharedDesign::from_fragment(&fragment).expect_err("refused");
        assert!(error.contains("mass_matrix"), "{error}");
    }

    /// Sizes whose product overflows are refused before nalgebra reads
    /// them (found by `mutated_links_never_panic` once the design grew a
    /// field and the seeded mutations shifted).
    #[test]
    fn a_matrix_claiming_a_huge_size_is_refused() {
        let shared = SharedDesign::from_settings(&Settings::for_system(System::pendulum()));
        let mut value = serde_json::to_value(&shared).expect("serialises");
        value["design"]["j1"] = serde_json::json!([[1.0], 4_294_967_296u64, 4_294_967_297u64]);
        let fragment = format!("{PREFIX}{}", percent_encode(&value.to_string()));
        let result = SharedDesign::from_fragment(&fragment);
        assert_eq!(
            result,
            Err("the shared link is broken: a matrix's size does not match its entries".into())
        );
    }

    use rand_chacha::rand_core::{RngCore, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use serde_json::Value;

    fn below(rng: &mut ChaCha8Rng, n: usize) -> usize {
        (rng.next_u64() % n.max(1) as u64) as usize
    }

    fn extreme(rng: &mut ChaCha8Rng) -> Value {
        let extremes = [
            Value::from(0),
            Value::from(-1),
            Value::from(1e308),
            Value::from(u64::MAX),
            Value::from(i64::MIN),
            Value::from("NaN"),
            Value::Null,
            Value::Array(vec![]),
            Value::Array(vec![Value::from(1e308); 2000]),
            serde_json::json!({"data": [1.0], "nrows": u64::MAX, "ncols": 2}),
            serde_json::json!([[1.0, 2.0], 18446744073709551615u64, 2]),
        ];
        extremes[below(rng, extremes.len())].clone()
    }

    /// A link from `doc` with one structure-aware mutation (extreme value,
    /// removed key, `other`'s subtree grafted, duplicated array), then
    /// sometimes a flipped byte or truncation of the fragment.
    fn mutated_link(rng: &mut ChaCha8Rng, mut doc: Value, other: &Value) -> String {
        // Pick a node by walking down at random (a JSON pointer).
        let mut pointer = String::new();
        while below(rng, 3) != 0 {
            let step = match doc.pointer(&pointer) {
                Some(Value::Object(map)) if !map.is_empty() => {
                    let keys: Vec<&String> = map.keys().collect();
                    keys[below(rng, keys.len())].clone()
                }
                Some(Value::Array(items)) if !items.is_empty() => {
                    below(rng, items.len()).to_string()
                }
                _ => break,
            };
            pointer = format!("{pointer}/{step}");
        }
        let graft = other.pointer(&pointer).cloned();
        let kind = below(rng, 4);
        let value = extreme(rng);
        let key = rng.next_u64() as usize;
        if let Some(node) = doc.pointer_mut(&pointer) {
            match (kind, node) {
                (0, node) => *node = value,
                (1, Value::Object(map)) if !map.is_empty() => {
                    let keys: Vec<String> = map.keys().cloned().collect();
                    map.remove(&keys[key % keys.len()]);
                }
                (2, node) => *node = graft.unwrap_or(value),
                (_, Value::Array(items)) => {
                    let copy = items.clone();
                    items.extend(copy);
                }
                (_, node) => *node = value,
            }
        }
        let fragment = format!("#{PREFIX}{}", percent_encode(&doc.to_string()));
        if below(rng, 4) != 0 {
            return fragment;
        }
        let mut bytes = fragment.into_bytes();
        let i = below(rng, bytes.len());
        if below(rng, 2) == 0 {
            bytes[i] ^= 1 << below(rng, 8);
        } else {
            bytes.truncate(i);
        }
        String::from_utf8_lossy(&bytes).into_owned()
    }

    /// Parses a link the way the explorer does and uses it: applied to the
    /// settings and, if `train` and the design is feasible, a trainer built
    /// from it takes a step. Returns (accepted, trained).
    fn use_link(fragment: &str, train: bool) -> (bool, bool) {
        let Ok(Some(shared)) = SharedDesign::from_fragment(fragment) else {
            return (false, false);
        };
        let mut settings = Settings::for_system(System::pendulum());
        shared.apply_to(&mut settings);
        assert!(limits::check_points(settings.config.points).is_ok());
        let valid = nidapbc_core::design::ValidDesign::new(
            settings.system.clone(),
            settings.design.clone(),
        );
        match valid {
            Ok(design) if train => {
                let mut trainer =
                    nidapbc_core::train::trainer::Trainer::new(design, settings.config);
                let _: bool = trainer.step();
                (true, true)
            }
            _ => (true, false),
        }
    }

    /// Seeded structure-aware mutations of real links (issue 16); no case
    /// may panic.
    #[test]
    fn mutated_links_never_panic() {
        use std::panic::{catch_unwind, AssertUnwindSafe};
        let docs: Vec<Value> = [System::pendulum(), System::double_pendulum()]
            .into_iter()
            .map(|system| {
                let shared = SharedDesign::from_settings(&Settings::for_system(system));
                serde_json::to_value(&shared).expect("serialises")
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(16);
        let start = web_time::Instant::now();
        let (mut cases, mut accepted, mut trained) = (0, 0, 0);
        while cases < 3000 && start.elapsed().as_secs_f64() < 3.0 {
            let which = below(&mut rng, 2);
            let fragment = mutated_link(&mut rng, docs[which].clone(), &docs[1 - which]);
            let outcome = catch_unwind(AssertUnwindSafe(|| use_link(&fragment, trained < 40)));
            let Ok((ok, built)) = outcome else {
                panic!("case {cases} panicked on this link:\n{fragment}");
            };
            accepted += usize::from(ok);
            trained += usize::from(built);
            cases += 1;
        }
        let secs = start.elapsed().as_secs_f64();
        println!(
            "share fuzz: {cases} links in {secs:.2} s ({:.0}/s), {accepted} accepted, {trained} trained a step",
            cases as f64 / secs
        );
        assert!(cases >= 200);
    }

    #[test]
    fn every_lesson_link_names_its_lesson() {
        for index in 0..LESSONS.len() {
            let fragment = lesson_fragment(index);
            assert_eq!(fragment, format!("lesson={}", index + 1));
            assert_eq!(lesson_from_fragment(&fragment), Ok(Some(index)));
            assert_eq!(
                lesson_from_fragment(&format!("#{fragment}")),
                Ok(Some(index))
            );
            // A lesson link is no design link, and the reverse.
            assert_eq!(SharedDesign::from_fragment(&fragment), Ok(None));
        }
        let design = SharedDesign::from_settings(&Settings::default()).to_fragment();
        assert_eq!(lesson_from_fragment(&design), Ok(None));
        assert_eq!(lesson_from_fragment(""), Ok(None));
    }

    #[test]
    fn a_lesson_link_without_a_lesson_is_an_error() {
        let past_the_end = format!("#lesson={}", LESSONS.len() + 1);
        for fragment in [
            "lesson=0",
            "lesson=",
            "lesson=two",
            "lesson=-1",
            &past_the_end,
        ] {
            let error = lesson_from_fragment(fragment).expect_err(fragment);
            assert!(error.contains("numbered 1 to"), "{error}");
        }
    }

    #[test]
    fn broken_fragments_are_errors_not_panics() {
        assert_eq!(SharedDesign::from_fragment(""), Ok(None));
        assert!(SharedDesign::from_fragment("design=%7").is_err());
        assert!(SharedDesign::from_fragment("design=%7B%7D").is_err());
    }
}
