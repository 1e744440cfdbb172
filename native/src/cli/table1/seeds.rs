//! `lab-native table1 --seeds N`: the same run for seeds `0..N` — on the `rig` plant each seed is
//! another physical unit — pooled per cell into success rates with their 95 % Wilson intervals
//! (`lab_core::eval::stats`), beside the per-seed rates. Besides the table's three models it runs the
//! paper-literal SysID (`SysidModel::paper_literal` of each seed's fit) on the same trials. The protocol
//! is docs/reproduction.md's "Table I on the `rig` plant".

use crate::error::{CliError, CliResult};
use crate::threads::Threads;
use lab_core::eval::stats::Rate;
use lab_core::eval::table1::{energy_diagnostic, Table1Config, Table1Run};
use lab_core::eval::trials::run_trials;
use serde_json::{json, Map, Value};
use std::time::Instant;

/// The rows of the pooled table, in order.
const ROWS: [&str; 4] = ["analytic", "sysid_paper", "sysid", "delan"];

/// One seed's outcome in one row of one cell.
#[derive(Clone, Copy)]
struct SeedOutcome {
    seed: u64,
    successes: u32,
    trials: u32,
    /// The model's energy diagnostic on that unit (`E_p / E* − 1` over the orbit, mean), when it has one.
    energy_error_mean: Option<f64>,
}

/// Successes and trials per seed of one row of one cell.
#[derive(Default, Clone)]
struct Tally {
    per_seed: Vec<SeedOutcome>,
}

impl Tally {
    fn add(&mut self, outcome: SeedOutcome) {
        self.per_seed.push(outcome);
    }
    fn json(&self) -> Value {
        let (s, n) = self.per_seed.iter().fold((0, 0), |(s, n), o| (s + o.successes, n + o.trials));
        let r = Rate::new(s, n);
        let mut rates: Vec<f64> = self
            .per_seed
            .iter()
            .map(|o| if o.trials == 0 { 0.0 } else { f64::from(o.successes) / f64::from(o.trials) })
            .collect();
        rates.sort_by(f64::total_cmp);
        let (min, median, max) = match rates.len() {
            0 => (None, None, None),
            k => (rates.first().copied(), Some(rates[k / 2]), rates.last().copied()),
        };
        json!({
            "rate": r.rate, "ci_low": r.ci_low, "ci_high": r.ci_high, "trials": r.trials, "successes": r.successes,
            "per_seed_min": min, "per_seed_median": median, "per_seed_max": max,
            "per_seed": self.per_seed.iter().map(|o| json!({
                "seed": o.seed, "successes": o.successes, "trials": o.trials, "energy_error_mean": o.energy_error_mean,
            })).collect::<Vec<_>>(),
        })
    }
}

/// Run `make(seed)` for every seed, pool and print (module docs).
pub fn run(seeds: u64, threads: usize, json_out: bool, make: impl Fn(u64) -> Table1Config) -> CliResult {
    let rig_only: Option<Vec<&str>> = make(0).rig_only.map(|v| v.iter().map(|e| e.id()).collect());
    let t0 = Instant::now();
    let mut exec = Threads::new(threads);
    // (system, plant) → row → tally, in the first seed's cell order.
    let mut cells: Vec<((String, String), Vec<Tally>)> = Vec::new();
    for seed in 0..seeds {
        let config = make(seed);
        let mut job = Table1Run::new(config).map_err(|e| CliError::Usage(format!("table1: {e}")))?;
        let t_seed = Instant::now();
        let result = job.run_to_end(&mut exec).map_err(|e| CliError::Failed(format!("table1, seed {seed}: {e}")))?;
        for (i, cell) in result.cells.iter().enumerate() {
            let key = (cell.system.id().to_string(), cell.plant.id().to_string());
            let idx = match cells.iter().position(|(k, _)| *k == key) {
                Some(p) => p,
                None => {
                    cells.push((key, vec![Tally::default(); ROWS.len()]));
                    cells.len() - 1
                }
            };
            let rows = &mut cells[idx].1;
            let by_id = |id: &str| cell.models.iter().find(|m| m.model.id() == id);
            for (r, id) in [(0, "analytic"), (2, "sysid"), (3, "delan")] {
                if let Some(m) = by_id(id) {
                    rows[r].add(SeedOutcome {
                        seed,
                        successes: m.successes,
                        trials: m.trials,
                        energy_error_mean: m.energy.as_ref().map(|e| e.orbit_error_mean),
                    });
                }
            }
            // The paper-literal SysID: the same fit, the potential's mass from the standard parameters.
            let (plant, gains, trials) = job.cell_trial_setup(i).expect("the cell exists");
            let (successes, energy_error_mean) = match job.sysid_fit(i) {
                Some(fit) => {
                    let literal = fit.model.paper_literal();
                    let summary = run_trials(plant, &literal, gains, trials)
                        .map_err(|e| CliError::Failed(format!("table1, seed {seed}: paper-literal SysID: {e}")))?;
                    // Against the nominal model, at the positions the table's own diagnostic uses.
                    let soft = plant.model.active_limits().soft;
                    let energy = energy_diagnostic(&literal, &plant.model, &[-0.4 * soft, 0.0, 0.4 * soft]);
                    (summary.successes, Some(energy.orbit_error_mean))
                }
                // No fit: every trial of that row fails, as in the table's own SysID row.
                None => (0, None),
            };
            rows[1].add(SeedOutcome { seed, successes, trials: trials.trials, energy_error_mean });
            let line: Vec<String> = ROWS
                .iter()
                .zip(rows.iter())
                .map(|(id, t)| {
                    let (a, b) = t.per_seed.last().map_or((0, 0), |o| (o.successes, o.trials));
                    format!("{id} {a}/{b}")
                })
                .collect();
            eprintln!(
                "seed {seed} {}/{}: {} ({:.0} s)",
                cell.system.id(),
                cell.plant.id(),
                line.join(", "),
                t_seed.elapsed().as_secs_f64()
            );
        }
    }
    let mut table = Map::new();
    for ((system, plant), rows) in &cells {
        let sys = table.entry(system.clone()).or_insert_with(|| Value::Object(Map::new()));
        let mut models = Map::new();
        for (id, t) in ROWS.iter().zip(rows) {
            models.insert((*id).to_string(), t.json());
        }
        sys.as_object_mut().expect("object").insert(plant.clone(), Value::Object(models));
    }
    let wall_s = t0.elapsed().as_secs_f64();
    let balancer = make(0).balancer.id();
    let out = json!({ "seeds": seeds, "balancer": balancer, "rig_only": rig_only, "table": table, "wall_s": wall_s, "threads": threads,
        "protocol": "docs/reproduction.md, Table I on the rig plant" });
    if json_out {
        println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
    } else {
        println!("| system | plant | model | successes | rate | 95 % Wilson interval | per-seed min / median / max |");
        println!("|---|---|---|---|---|---|---|");
        for ((system, plant), rows) in &cells {
            for (id, t) in ROWS.iter().zip(rows) {
                let v = t.json();
                let f = |k: &str| v[k].as_f64().map_or("–".to_string(), |x| format!("{x:.2}"));
                println!(
                    "| {system} | {plant} | {id} | {}/{} | {} | {} – {} | {} / {} / {} |",
                    v["successes"],
                    v["trials"],
                    f("rate"),
                    f("ci_low"),
                    f("ci_high"),
                    f("per_seed_min"),
                    f("per_seed_median"),
                    f("per_seed_max")
                );
            }
        }
        let effects = match &rig_only {
            None => "every rig effect".to_string(),
            Some(v) if v.is_empty() => "no rig effect".to_string(),
            Some(v) => format!("only the rig effects {}", v.join(", ")),
        };
        println!("\n{seeds} seeds, {balancer} balancer, {effects}, {wall_s:.0} s wall");
    }
    Ok(())
}
