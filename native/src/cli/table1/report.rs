//! The report of `lab-native table1`: the result as one JSON object (`--json`, `table1.json`) and as
//! markdown (Table I beside the paper's values, the nMSE, the models in brief; `table1.md`).

use lab_core::any_model::ModelKind;
use lab_core::eval::table1::{paper_column, paper_success_rate, short_name, Stage, Table1Result, Table1Run};
use lab_core::sim::PlantMode;
use lab_core::systems::System;
use serde_json::{json, Map, Value};
use std::fmt::Write as _;

/// The JSON report of the run (`--json`, `table1.json`): `to_json` with the shell's additions —
/// `timings_s` (the wall time `total_s` and per cell the seconds of each stage, `timings[cell]`),
/// `threads`, `quick` and the build.
pub(super) fn json_report(
    result: &Table1Result,
    job: &Table1Run,
    timings: &[Vec<(Stage, f64)>],
    total_s: f64,
    threads: usize,
    quick: bool,
) -> Value {
    let mut report = to_json(result);
    if let Value::Object(o) = &mut report {
        let mut cells_t = Map::new();
        for (i, row) in timings.iter().enumerate() {
            let (system, plant) = job.cell_id(i).expect("cell exists");
            let stages: Map<String, Value> = row.iter().map(|(s, t)| (s.id().to_string(), json!(t))).collect();
            let entry = cells_t.entry(system.id().to_string()).or_insert_with(|| Value::Object(Map::new()));
            if let Value::Object(e) = entry {
                e.insert(plant.id().into(), Value::Object(stages));
            }
        }
        o.insert("timings_s".into(), json!({ "total": total_s, "cells": Value::Object(cells_t) }));
        o.insert("threads".into(), json!(threads));
        o.insert("quick".into(), json!(quick));
        o.insert(
            "build".into(),
            json!(if cfg!(debug_assertions) { "debug assertions on (not a release build)" } else { "release" }),
        );
    }
    report
}

/// The report as one JSON object: `table1` (`{system: {plant: {model: success_rate}}}`), `nmse`
/// (`{system: {plant: {model: {"forward": [..], "inverse": [..]}}}}`), `paper` (the paper's Table I in
/// the same shape), `seed`, `trials`, `config`, and per cell the details (`cells`: exploration and
/// test data, SysID rank, condition number and flags, DeLaN's training, per model the trials, the
/// full nMSE with the decomposition errors and the energy diagnostics).
fn to_json(result: &Table1Result) -> Value {
    let mut table = Map::new();
    let mut nmse = Map::new();
    let mut paper = Map::new();
    let mut cells = Map::new();
    for c in &result.cells {
        let mut rates = Map::new();
        let mut errs = Map::new();
        let mut prates = Map::new();
        let mut models = Map::new();
        for m in &c.models {
            rates.insert(m.model.id().into(), json!(m.success_rate));
            errs.insert(
                m.model.id().into(),
                match &m.nmse {
                    Some(e) => json!({ "forward": e.forward.nmse, "inverse": e.inverse.nmse }),
                    None => Value::Null,
                },
            );
            prates.insert(m.model.id().into(), json!(paper_success_rate(c.system, c.plant, m.model)));
            models.insert(m.model.id().into(), serde_json::to_value(m).unwrap_or(Value::Null));
        }
        let entry = |map: &mut Map<String, Value>, v: Value| {
            if let Some(Value::Object(o)) = map.get_mut(c.system.id()) {
                o.insert(c.plant.id().into(), v);
            } else {
                let mut o = Map::new();
                o.insert(c.plant.id().into(), v);
                map.insert(c.system.id().into(), Value::Object(o));
            }
        };
        entry(&mut table, Value::Object(rates));
        entry(&mut nmse, Value::Object(errs));
        entry(&mut paper, Value::Object(prates));
        entry(
            &mut cells,
            json!({
                "paper_column": paper_column(c.plant),
                "exploration": c.exploration,
                "test": c.test,
                "sysid": c.sysid,
                "delan": c.delan,
                "models": Value::Object(models),
            }),
        );
    }
    json!({
        "table1": Value::Object(table),
        "nmse": Value::Object(nmse),
        "paper": { "table1": Value::Object(paper) },
        "seed": result.config.seed,
        "trials": result.config.trials,
        "config": result.config,
        "cells": Value::Object(cells),
    })
}

/// Table I as a markdown table: rows = models, columns = each system's Sim (ideal plant) and Real
/// (realistic plant) success rates, as in the paper. With `with_paper`, each entry is followed by
/// the paper's value in parentheses.
fn markdown_table(result: &Table1Result, with_paper: bool) -> String {
    let mut columns: Vec<(System, PlantMode)> = Vec::new();
    for c in &result.cells {
        columns.push((c.system, c.plant));
    }
    let mut o = String::from("| Model |");
    for (s, p) in &columns {
        o.push_str(&format!(" {} {} ({}) |", short_name(*s), paper_column(*p), p.id()));
    }
    o.push_str("\n|---|");
    for _ in &columns {
        o.push_str("---|");
    }
    o.push('\n');
    for kind in ModelKind::ALL {
        o.push_str(&format!("| {} |", kind.paper_name()));
        for (s, p) in &columns {
            let rate = result.cell(*s, *p).map(|c| c.model(kind).success_rate);
            let mut cell = rate.map_or("—".into(), |r| format!("{r:.2}"));
            if with_paper {
                if let Some(pr) = paper_success_rate(*s, *p, kind) {
                    cell.push_str(&format!(" ({pr:.2})"));
                }
            }
            o.push_str(&format!(" {cell} |"));
        }
        o.push('\n');
    }
    o
}

/// The nMSE per joint (forward and inverse) of every model in every cell, as a markdown table.
fn nmse_markdown_table(result: &Table1Result) -> String {
    let mut o = String::from(
        "| System | Plant | Model | forward nMSE (active) | forward nMSE (passive) | inverse nMSE (active) | inverse nMSE (passive) |\n|---|---|---|---|---|---|---|\n",
    );
    for c in &result.cells {
        for m in &c.models {
            let f =
                |v: Option<&Vec<f64>>, j: usize| v.and_then(|v| v.get(j)).map_or("—".into(), |x| format!("{x:.3e}"));
            let e = m.nmse.as_ref();
            o.push_str(&format!(
                "| {} | {} ({}) | {} | {} | {} | {} | {} |\n",
                short_name(c.system),
                paper_column(c.plant),
                c.plant.id(),
                m.model.paper_name(),
                f(e.map(|e| &e.forward.nmse), 0),
                f(e.map(|e| &e.forward.nmse), 1),
                f(e.map(|e| &e.inverse.nmse), 0),
                f(e.map(|e| &e.inverse.nmse), 1),
            ));
        }
    }
    o
}

/// The markdown printed (and written as `table1.md`): Table I with the paper's values, the nMSE,
/// per cell the models in brief, the preprocessing and the wall time `total_s`.
pub(super) fn render_markdown(result: &Table1Result, total_s: f64) -> String {
    let c = &result.config;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "## Table I — success rate of {} swing-ups (seed {}; the paper's value in parentheses)\n",
        c.trials, c.seed
    );
    o.push_str(&markdown_table(result, true));
    let _ = writeln!(
        o,
        "\nSim = ideal plant; Real = the realistic plant (stiction, quantised encoders, filtered velocities, \
         actuation delay, motor noise), which stands in for the paper's physical rigs."
    );
    let _ = writeln!(o, "\n## nMSE on the held-out swing-up (Fig. 4)\n");
    o.push_str(&nmse_markdown_table(result));
    let _ = writeln!(o, "\n## Models\n");
    for cell in &result.cells {
        let s = &cell.sysid;
        let rank = match (s.full_rank, s.base_rank) {
            (Some(f), Some(b)) => format!(
                "standard regressor rank {}/{}, base rank {}/{}, base condition number {}",
                f[0],
                f[1],
                b[0],
                b[1],
                s.base_condition_number.map_or("∞".into(), |c| format!("{c:.1}"))
            ),
            _ => format!("fit failed: {}", s.error.as_deref().unwrap_or("?")),
        };
        let warnings: Vec<&str> = s.flags.iter().filter(|f| f.1 == "warning").map(|f| f.0.as_str()).collect::<Vec<_>>();
        let _ = writeln!(
            o,
            "- {} {} ({}): SysID {rank}, warnings: {}; DeLaN {} steps on {} samples, test loss {}",
            short_name(cell.system),
            paper_column(cell.plant),
            cell.plant.id(),
            if warnings.is_empty() { "none".to_string() } else { warnings.join(", ") },
            cell.delan.steps,
            cell.delan.train_samples,
            cell.delan.final_test.map_or("—".into(), |t| format!("{:.3e}", t.total)),
        );
        for m in &cell.models {
            if let Some(e) = &m.energy {
                let _ = writeln!(
                    o,
                    "  - {}: E* orbit error {:+.2} % [{:+.2}, {:+.2}] %, kinetic × {:.3}, potential × {:.3}",
                    m.model.paper_name(),
                    100.0 * e.orbit_error_mean,
                    100.0 * e.orbit_error_min,
                    100.0 * e.orbit_error_max,
                    e.kinetic_scale,
                    e.potential_scale
                );
            }
        }
    }
    let pre = &c.delan_data;
    let deriv = match c.sysid.derivatives {
        lab_core::sysid::fit::Derivatives::Recorded => "as recorded".to_string(),
        lab_core::sysid::fit::Derivatives::ZeroPhase { cutoff_rad_s } => format!("zero-phase {cutoff_rad_s} rad/s"),
    };
    let _ = writeln!(
        o,
        "\nPreprocessing: SysID derivatives {deriv}, parallel filter {} rad/s; DeLaN derivatives zero-phase {} rad/s, \
         motor force {}.",
        c.sysid.parallel_filter_rad_s,
        pre.derivative_cutoff_rad_s,
        if pre.filter_torque { "through the same low-pass" } else { "unfiltered" }
    );
    let _ = writeln!(o, "Wall time {total_s:.1} s.");
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use lab_core::delan::train::Serial;
    use lab_core::eval::table1::Table1Config;

    /// The core test's tiny run (`core/tests/eval/table1.rs`): one cell, Furuta on the realistic plant.
    fn tiny() -> Table1Config {
        Table1Config::tiny(System::Furuta, PlantMode::Realistic, 5)
    }

    #[test]
    fn the_report_of_a_tiny_run_has_table_i_the_nmse_and_the_papers_values() {
        let result = Table1Run::new(tiny()).unwrap().run_to_end(&mut Serial { shards: 2 }).unwrap();
        let json = to_json(&result);
        for key in ["table1", "nmse", "paper", "seed", "trials", "config", "cells"] {
            assert!(json.get(key).is_some(), "missing {key}");
        }
        let rate = &json["table1"]["furuta"]["realistic"];
        for kind in ModelKind::ALL {
            assert!(rate[kind.id()].is_number());
            assert_eq!(json["nmse"]["furuta"]["realistic"][kind.id()]["forward"].as_array().map(Vec::len), Some(2));
        }
        assert_eq!(json["paper"]["table1"]["furuta"]["realistic"]["sysid"], 0.0);
        let md = markdown_table(&result, true);
        assert!(md.contains("| DeLaN |") && md.contains("Furuta Real (realistic)") && md.contains("(0.90)"), "{md}");
    }
}
