//! The plant editor's state: a plant file as the text fields a person
//! types, checked by the core on every change, so the panel
//! (`plant_editor_panel`) shows each error under its field as you type.

use nidapbc_core::plant_file::{
    BaselineSection, CheckSection, DesignSection, DomainSection, DrawingKind, DrawingSection,
    EnergySection, Entry, FilePlant, Parameters, PlantFile, PlantFileError,
};

/// The editor's fields (all text) and the last check of them.
#[derive(Clone, Debug)]
pub struct PlantDraft {
    pub name: String,
    pub about: String,
    /// The coordinates' names, separated by commas.
    pub coordinates: String,
    /// Parameter names and their values as typed.
    pub parameters: Vec<(String, String)>,
    pub mass_matrix: Vec<Vec<String>>,
    pub potential: String,
    pub damping: Vec<Vec<String>>,
    /// `G`, n × m (constant); `None`: every coordinate actuated (`G = I`).
    pub input_matrix: Option<Vec<Vec<String>>>,
    pub q_star: Vec<String>,
    pub q_range: Vec<[String; 2]>,
    pub p_max: Vec<String>,
    pub drawing: DrawingKind,
    pub links: Vec<String>,
    /// The sections the editor has no fields for (a known solution, a
    /// suggested design, the check's states), carried through unchanged.
    pub baseline: Option<BaselineSection>,
    pub design_section: Option<DesignSection>,
    pub check_section: Option<CheckSection>,
    /// The plant the fields describe, or the first thing wrong with them.
    pub checked: Result<FilePlant, PlantFileError>,
}

fn text_rows(rows: &[Vec<Entry>]) -> Vec<Vec<String>> {
    rows.iter()
        .map(|row| row.iter().map(Entry::text).collect())
        .collect()
}

fn entry_rows(rows: &[Vec<String>]) -> Vec<Vec<Entry>> {
    rows.iter()
        .map(|row| row.iter().map(|t| Entry::Formula(t.clone())).collect())
        .collect()
}

impl PlantDraft {
    /// The fields of a plant file.
    pub fn of(file: &PlantFile) -> Self {
        let n = file.coordinates.len();
        let mut draft = Self {
            name: file.name.clone(),
            about: file.about.clone(),
            coordinates: file.coordinates.join(", "),
            parameters: file
                .parameters
                .0
                .iter()
                .map(|(name, value)| (name.clone(), format_value(*value)))
                .collect(),
            mass_matrix: text_rows(&file.energy.mass_matrix),
            potential: file.energy.potential.text(),
            damping: file
                .energy
                .damping
                .as_deref()
                .map_or_else(|| vec![vec!["0".to_owned(); n]; n], text_rows),
            input_matrix: file.energy.input_matrix.as_deref().map(text_rows),
            q_star: file.domain.q_star.iter().map(Entry::text).collect(),
            q_range: file
                .domain
                .q_range
                .iter()
                .map(|pair| {
                    [
                        pair.first().map(Entry::text).unwrap_or_default(),
                        pair.get(1).map(Entry::text).unwrap_or_default(),
                    ]
                })
                .collect(),
            p_max: file.domain.p_max.iter().map(Entry::text).collect(),
            drawing: file.drawing.as_ref().map_or(DrawingKind::Bars, |d| d.kind),
            links: file
                .drawing
                .as_ref()
                .map(|d| d.links.iter().map(Entry::text).collect())
                .unwrap_or_default(),
            baseline: file.baseline.clone(),
            design_section: file.design.clone(),
            check_section: file.check.clone(),
            checked: FilePlant::new(file.clone()),
        };
        draft.fit_to_coordinates();
        draft.check();
        draft
    }

    /// The coordinates' names as typed (empty names dropped).
    pub fn coordinate_names(&self) -> Vec<String> {
        self.coordinates
            .split(',')
            .map(str::trim)
            .filter(|name| !name.is_empty())
            .map(str::to_owned)
            .collect()
    }

    /// Grows or shrinks every per-coordinate field to the coordinates
    /// typed (up to the core's limit), keeping what was there.
    pub fn fit_to_coordinates(&mut self) {
        let n = self
            .coordinate_names()
            .len()
            .clamp(1, nidapbc_core::limits::MAX_COORDINATES);
        let square = |rows: &mut Vec<Vec<String>>, fill: &dyn Fn(usize, usize) -> String| {
            rows.resize_with(n, Vec::new);
            for (i, row) in rows.iter_mut().enumerate() {
                let len = row.len();
                if len < n {
                    row.extend((len..n).map(|j| fill(i, j)));
                }
                row.truncate(n);
            }
        };
        square(&mut self.mass_matrix, &|i, j| {
            if i == j { "1" } else { "0" }.to_owned()
        });
        square(&mut self.damping, &|_, _| "0".to_owned());
        if let Some(rows) = &mut self.input_matrix {
            let m = rows.first().map_or(1, Vec::len).clamp(1, n);
            rows.resize_with(n, || vec!["0".to_owned(); m]);
            for row in rows.iter_mut() {
                row.resize(m, "0".to_owned());
            }
        }
        self.q_star.resize(n, "0".to_owned());
        self.q_range
            .resize_with(n, || ["-pi".to_owned(), "pi".to_owned()]);
        self.p_max.resize(n, "2".to_owned());
        match self.drawing {
            DrawingKind::AbsoluteChain | DrawingKind::RelativeChain | DrawingKind::UprightChain => {
                self.links.resize(n, "1".to_owned());
            }
            DrawingKind::CartPole => self.links.resize(1, "1".to_owned()),
            // Drawn from the coordinates alone.
            DrawingKind::BallBeam | DrawingKind::InertiaWheel => self.links.clear(),
            DrawingKind::Bars => {}
        }
    }

    /// The number of inputs `m` (`None`: every coordinate actuated).
    pub fn inputs(&self) -> Option<usize> {
        self.input_matrix
            .as_ref()
            .map(|rows| rows.first().map_or(0, Vec::len))
    }

    /// Sets the number of inputs: `None` actuates every coordinate
    /// (`G = I`); `Some(m)` gives an n × m `G` whose columns act on the
    /// last `m` coordinates, entries the person then edits.
    pub fn set_inputs(&mut self, inputs: Option<usize>) {
        let n = self.mass_matrix.len();
        self.input_matrix = inputs.map(|m| {
            let m = m.clamp(1, n);
            (0..n)
                .map(|i| {
                    (0..m)
                        .map(|k| if i + m == n + k { "1" } else { "0" }.to_owned())
                        .collect()
                })
                .collect()
        });
        self.check();
    }

    /// The plant file the fields describe (a value that is not a number is
    /// refused, naming its parameter).
    pub fn to_file(&self) -> Result<PlantFile, PlantFileError> {
        let mut parameters = Vec::with_capacity(self.parameters.len());
        for (name, value) in &self.parameters {
            let name = name.trim();
            if name.is_empty() {
                continue;
            }
            let parsed: f64 = value.trim().parse().map_err(|_| PlantFileError {
                key: format!("parameters.{name}"),
                column: None,
                message: format!("`{}` is not a number", value.trim()),
            })?;
            parameters.push((name.to_owned(), parsed));
        }
        Ok(PlantFile {
            name: self.name.trim().to_owned(),
            about: self.about.trim().to_owned(),
            coordinates: self.coordinate_names(),
            parameters: Parameters(parameters),
            energy: EnergySection {
                mass_matrix: entry_rows(&self.mass_matrix),
                potential: Entry::Formula(self.potential.clone()),
                damping: Some(entry_rows(&self.damping)),
                input_matrix: self.input_matrix.as_deref().map(entry_rows),
            },
            domain: DomainSection {
                q_star: self
                    .q_star
                    .iter()
                    .map(|t| Entry::Formula(t.clone()))
                    .collect(),
                q_range: self
                    .q_range
                    .iter()
                    .map(|[low, high]| {
                        vec![Entry::Formula(low.clone()), Entry::Formula(high.clone())]
                    })
                    .collect(),
                p_max: self
                    .p_max
                    .iter()
                    .map(|t| Entry::Formula(t.clone()))
                    .collect(),
            },
            baseline: self.baseline.clone(),
            design: self.design_section.clone(),
            drawing: (self.drawing != DrawingKind::Bars).then(|| DrawingSection {
                kind: self.drawing,
                links: self
                    .links
                    .iter()
                    .map(|t| Entry::Formula(t.clone()))
                    .collect(),
            }),
            check: self.check_section.clone(),
        })
    }

    /// Types `text` into the field of plant-file key `key` (`name`,
    /// `coordinates`, `parameters.k` (added if new), `energy.potential`,
    /// `energy.mass_matrix[i][j]`, `energy.damping[i][j]`,
    /// `energy.input_matrix[i][k]` (of an underactuated draft),
    /// `domain.q_star[i]`, `domain.q_range[i][0]` or `[1]`,
    /// `domain.p_max[i]`) and checks the fields again, as the editor does
    /// on a keystroke; `Err` names a key the editor has no field for.
    pub fn set_field(&mut self, key: &str, text: &str) -> Result<(), String> {
        let indices = |rest: &str| -> Option<Vec<usize>> {
            rest.strip_prefix('[')?
                .strip_suffix(']')?
                .split("][")
                .map(|i| i.parse().ok())
                .collect()
        };
        let no_field = || format!("the plant editor has no field `{key}`");
        let text = text.to_owned();
        if key == "name" {
            self.name = text;
        } else if key == "coordinates" {
            self.coordinates = text;
            self.fit_to_coordinates();
        } else if let Some(name) = key.strip_prefix("parameters.") {
            match self.parameters.iter_mut().find(|(n, _)| n == name) {
                Some((_, value)) => *value = text,
                None => self.parameters.push((name.to_owned(), text)),
            }
        } else if key == "energy.potential" {
            self.potential = text;
        } else {
            let (field, rest) = key.split_at(key.find('[').ok_or_else(no_field)?);
            let at = indices(rest).ok_or_else(no_field)?;
            let slot = match (field, at.as_slice()) {
                ("energy.mass_matrix", [i, j]) => {
                    self.mass_matrix.get_mut(*i).and_then(|r| r.get_mut(*j))
                }
                ("energy.damping", [i, j]) => self.damping.get_mut(*i).and_then(|r| r.get_mut(*j)),
                ("energy.input_matrix", [i, k]) => self
                    .input_matrix
                    .as_mut()
                    .and_then(|rows| rows.get_mut(*i))
                    .and_then(|r| r.get_mut(*k)),
                ("domain.q_star", [i]) => self.q_star.get_mut(*i),
                ("domain.q_range", [i, k]) => self.q_range.get_mut(*i).and_then(|r| r.get_mut(*k)),
                ("domain.p_max", [i]) => self.p_max.get_mut(*i),
                _ => None,
            };
            *slot.ok_or_else(no_field)? = text;
        }
        self.check();
        Ok(())
    }

    /// Checks the fields again (after any edit).
    pub fn check(&mut self) {
        self.checked = self.to_file().and_then(FilePlant::new);
    }

    /// The error to show under the field `key`, if it is that field's.
    pub fn error_at(&self, key: &str) -> Option<&PlantFileError> {
        self.checked.as_ref().err().filter(|e| e.key == key)
    }

    /// An error no single field shows (the file as a whole, a key the
    /// editor has no field for).
    pub fn unplaced_error(&self, placed: &[String]) -> Option<&PlantFileError> {
        self.checked
            .as_ref()
            .err()
            .filter(|e| !placed.contains(&e.key))
    }
}

/// A parameter's value as the editor shows it (shortest round trip).
fn format_value(value: f64) -> String {
    format!("{value}")
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_field_typed_by_its_key_is_checked_like_a_keystroke() {
        let plant = nidapbc_core::plant_file::shipped("pendulum").expect("shipped");
        let mut draft = PlantDraft::of(plant.file());
        draft
            .set_field("parameters.k", "3")
            .expect("a new parameter");
        draft
            .set_field(
                "energy.potential",
                "m*g*l*(1 - cos(q)) + k/2*(q - q_rest)^2",
            )
            .expect("a field");
        let error = draft
            .error_at("energy.potential")
            .expect("shown under the potential");
        assert_eq!(error.column, Some(31), "{error}");
        draft
            .set_field("energy.potential", "m*g*l*(1 - cos(q)) + k/2*q^2")
            .expect("a field");
        let plant = draft.checked.as_ref().expect("valid");
        assert_eq!(plant.file().parameters.get("k"), Some(3.0));
        draft
            .set_field("domain.q_range[0][1]", "1")
            .expect("a field");
        assert_eq!(
            draft.checked.as_ref().err().map(|e| e.key.as_str()),
            Some("domain.q_star[0]"),
            "q* = π/2 outside [0, 1]"
        );
        assert!(draft.set_field("energy.mass_matrix[1][0]", "1").is_err());
        assert!(draft.set_field("domain.colour", "red").is_err());
    }

    use super::*;
    use nidapbc_core::plant_file::{shipped, SHIPPED};

    #[test]
    fn every_shipped_plant_survives_the_editor() {
        for (name, _) in SHIPPED {
            let plant = shipped(name).expect("shipped");
            let draft = PlantDraft::of(plant.file());
            let again = draft.checked.as_ref().expect("the editor's plant is valid");
            assert_eq!(again.dof(), plant.dof(), "{name}");
            let q: Vec<f64> = (0..plant.dof()).map(|i| 0.3 + 0.2 * i as f64).collect();
            use nidapbc_core::plant::MechanicalSystem;
            assert_eq!(again.mass_matrix(&q), plant.mass_matrix(&q), "{name}: M(q)");
            assert_eq!(again.potential(&q), plant.potential(&q), "{name}: V(q)");
            assert_eq!(again.input_matrix(), plant.input_matrix(), "{name}: G");
            assert_eq!(again.file().baseline, plant.file().baseline, "{name}");
            assert_eq!(again.check_states(), plant.check_states(), "{name}");
        }
    }

    #[test]
    fn a_typo_is_shown_under_its_field() {
        let mut draft = PlantDraft::of(shipped("pendulum").expect("shipped").file());
        draft.potential = "m*g*l*(1 - cos(qq))".into();
        draft.check();
        let error = draft
            .error_at("energy.potential")
            .expect("an error under the potential");
        assert!(error.message.contains("unknown name `qq`"), "{error:?}");
        assert_eq!(error.column, Some(16), "{error:?}");
        draft.potential = "m*g*l*(1 - cos(q))".into();
        draft.check();
        assert!(draft.checked.is_ok(), "fixed");
        draft.parameters[0].1 = "heavy".into();
        draft.check();
        assert!(
            draft.error_at("parameters.m").is_some(),
            "a value that is no number"
        );
    }

    #[test]
    fn adding_a_coordinate_grows_every_field() {
        let mut draft = PlantDraft::of(shipped("pendulum").expect("shipped").file());
        draft.coordinates = "q, r".into();
        draft.fit_to_coordinates();
        assert_eq!(draft.mass_matrix.len(), 2, "rows");
        assert!(
            draft.mass_matrix.iter().all(|row| row.len() == 2),
            "columns"
        );
        assert_eq!(
            (draft.q_star.len(), draft.q_range.len(), draft.p_max.len()),
            (2, 2, 2)
        );
        assert_eq!(draft.mass_matrix[0][0], "m*l^2", "kept");
    }

    #[test]
    fn a_draft_can_be_made_underactuated_and_back() {
        use nidapbc_core::plant::MechanicalSystem;
        let mut draft = PlantDraft::of(shipped("double_pendulum").expect("shipped").file());
        assert_eq!(draft.inputs(), None, "fully actuated");
        draft.set_inputs(Some(1));
        assert_eq!(
            draft.input_matrix,
            Some(vec![vec!["0".to_owned()], vec!["1".to_owned()]]),
            "the elbow actuated"
        );
        let plant = draft.checked.as_ref().expect("valid");
        assert!(plant.is_underactuated());
        draft
            .set_field("energy.input_matrix[0][0]", "1")
            .expect("a field");
        draft
            .set_field("energy.input_matrix[1][0]", "0")
            .expect("a field");
        let plant = draft.checked.as_ref().expect("valid");
        assert_eq!(plant.input_matrix()[(0, 0)], 1.0, "the shoulder");
        draft
            .set_field("energy.input_matrix[0][0]", "0")
            .expect("a field");
        assert_eq!(
            draft.checked.as_ref().err().map(|e| e.key.as_str()),
            Some("energy.input_matrix"),
            "G = 0 has not rank 1"
        );
        draft.set_inputs(None);
        assert!(!draft.checked.as_ref().expect("valid").is_underactuated());
    }
}
