//! `nidapbc train --system inertia-wheel|ball-beam` and the check of an
//! underactuated weights file (SPEC §9).

use anyhow::{bail, Context, Result};
use std::process::ExitCode;
use web_time::Instant;

use nidapbc_core::check::under::{check, passes, UnderCheckConfig, UnderCheckReport};
use nidapbc_core::limits;
use nidapbc_core::under::design::{InertiaDesign, UnderDesign};
use nidapbc_core::under::model::UnderModel;
use nidapbc_core::under::plant::UnderPlant;
use nidapbc_core::under::train::{UnderTrainConfig, UnderTrainer};
use nidapbc_core::weights::under as file;

use crate::args::TrainArgs;

/// The flags of the paper's plants that mean nothing here, refused by name.
fn refuse_fully_actuated_flags(args: &TrainArgs) -> Result<()> {
    let given = [
        (args.j1.is_some(), "--j1"),
        (args.j2.is_some(), "--j2"),
        (args.lambda.is_some(), "--lambda"),
        (args.rate.is_some(), "--rate"),
        (args.g_d.is_some(), "--g-d"),
        (args.q_star.is_some(), "--q-star"),
        (args.p_max.is_some(), "--p-max"),
        (args.literal, "--literal"),
        (args.lr.is_some(), "--lr"),
        (args.optimizer.is_some(), "--optimizer"),
        (args.gn_adam_steps.is_some(), "--gn-adam-steps"),
        (args.max_adam_steps.is_some(), "--max-adam-steps"),
        (
            args.max_lbfgs_iterations.is_some(),
            "--max-lbfgs-iterations",
        ),
        (args.resample_every.is_some(), "--resample-every"),
        (
            args.lbfgs_resample_every.is_some(),
            "--lbfgs-resample-every",
        ),
        (args.sample_margin.is_some(), "--sample-margin"),
        (args.edge_fraction.is_some(), "--edge-fraction"),
        (args.lbfgs_memory.is_some(), "--lbfgs-memory"),
        (args.robust.is_some(), "--robust"),
    ];
    if let Some((_, flag)) = given.iter().find(|(g, _)| *g) {
        bail!(
            "{flag} applies to the fully actuated plants only; the underactuated ones take \
             --param, --m-d, --k-v, --c, --baseline-gain, --learn-inertia, --m-d11, --seed, \
             --points, --hidden, --max-steps, --until-solved, --init"
        );
    }
    Ok(())
}

/// The design and training configuration the arguments describe.
pub fn setup(args: &TrainArgs, plant: &mut UnderPlant) -> Result<(UnderDesign, UnderTrainConfig)> {
    refuse_fully_actuated_flags(args)?;
    for text in &args.params {
        let Some((name, value)) = text.split_once('=') else {
            bail!("--param takes name=value (got '{text}')");
        };
        let value: f64 = value
            .trim()
            .parse()
            .with_context(|| format!("--param {name}: '{value}' is not a number"))?;
        if !plant.set_param(name.trim(), value) {
            let known: Vec<String> = plant.params().into_iter().map(|(n, _)| n).collect();
            bail!(
                "--param: the {} has no parameter '{}' (it has {})",
                plant.title(),
                name.trim(),
                known.join(", ")
            );
        }
    }
    plant
        .validate()
        .map_err(|e| anyhow::anyhow!("--param: {e}"))?;
    let mut design = UnderDesign::default_for(plant);
    if let Some(m_d) = &args.m_d {
        let [a1, a2, a3] = m_d[..] else {
            bail!("--m-d takes three numbers a1,a2,a3 (got {})", m_d.len());
        };
        design.inertia = InertiaDesign::Constant { a1, a2, a3 };
    }
    if args.learn_inertia {
        let Some(learned) = InertiaDesign::learned_for(plant) else {
            bail!("--learn-inertia applies to the ball and beam and to plant files with a linearised start");
        };
        design.inertia = match args.m_d11 {
            Some(m_d11_star) => InertiaDesign::Learned { m_d11_star },
            None => learned,
        };
    } else if args.m_d11.is_some() {
        bail!("--m-d11 needs --learn-inertia");
    }
    if let Some(text) = &args.k_v {
        design.k_v = text.trim().parse().with_context(|| {
            format!("--k-v: '{text}' is not a number (one input: K_v is a scalar)")
        })?;
    }
    if let Some(c) = args.c {
        design.c = c;
    }
    if let Some(gain) = args.baseline_gain {
        design.baseline_gain = gain;
    }
    design.validate(plant).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut config = UnderTrainConfig::default_for(&design);
    config.seed = args.seed;
    if let Some(points) = args.points {
        limits::check_points(points).map_err(|e| anyhow::anyhow!("--points: {e}"))?;
        config.points = points;
    }
    if let Some(hidden) = &args.hidden {
        limits::check_hidden(hidden).map_err(|e| anyhow::anyhow!("--hidden: {e}"))?;
        config.network.hidden = hidden.clone();
    }
    if let Some(steps) = args.max_steps.or(args.max_gn_iterations) {
        config.max_iterations = steps;
    }
    Ok((design, config))
}

/// Iterations between two checks of `--until-solved`.
const CHECK_EVERY: u64 = 20;

/// `nidapbc train` for an underactuated plant.
pub fn train(args: &TrainArgs, mut plant: UnderPlant) -> Result<ExitCode> {
    let (design, config) = setup(args, &mut plant)?;
    let check_config = UnderCheckConfig {
        // The basins are reported by `nidapbc check`; not needed to stop.
        basin_grid: 0,
        ..UnderCheckConfig::default_for(&plant)
    };
    let mut trainer = match &args.init {
        None => UnderTrainer::new(plant, design, config).map_err(|e| anyhow::anyhow!("{e}"))?,
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            let trained = file::from_json(&text).with_context(|| {
                format!(
                    "--init: {} is not an underactuated weights file",
                    path.display()
                )
            })?;
            let mut config = config;
            let hidden = trained.nets.v_d.sizes[1..trained.nets.v_d.sizes.len() - 1].to_vec();
            if args.hidden.is_some() && hidden != config.network.hidden {
                bail!(
                    "--init: {} has hidden layers {hidden:?}; --hidden asks for {:?}",
                    path.display(),
                    config.network.hidden
                );
            }
            config.network.hidden = hidden;
            eprintln!("warm start from {}", path.display());
            UnderTrainer::warm_from(&trained, plant, design, config)
                .map_err(|e| anyhow::anyhow!("--init: {}: {e}", path.display()))?
        }
    };
    let start = Instant::now();
    let mut solved = None;
    let mut checks = 0;
    let stops_when_solved = args.stops_when_solved();
    loop {
        let more = (0..CHECK_EVERY).all(|_| trainer.step());
        report_progress(&trainer);
        if stops_when_solved {
            checks += 1;
            if passes(&trainer.model(), &check_config).is_some() {
                solved = Some(true);
                break;
            }
        }
        if !more {
            break;
        }
    }
    if stops_when_solved {
        let passed = solved == Some(true);
        eprintln!(
            "{} after {:.2} s of training ({} Gauss-Newton iterations, {checks} checks, {:.1} s wall)",
            if passed {
                "the solved check passed"
            } else {
                "the solved check NOT passed: training ended"
            },
            trainer.elapsed_s(),
            trainer.iterations(),
            start.elapsed().as_secs_f64()
        );
        // Only --until-solved makes an unsolved run a failure.
        solved = args.until_solved.then_some(passed);
    }
    let model = trainer.model();
    std::fs::write(&args.out, file::to_json(&model))
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    eprintln!(
        "wrote {} ({} Gauss-Newton iterations, {:.2} s of training)",
        args.out.display(),
        trainer.iterations(),
        trainer.elapsed_s()
    );
    Ok(if solved == Some(false) {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

fn report_progress(trainer: &UnderTrainer) {
    let t = trainer.last_terms();
    eprintln!(
        "iteration {:>5} {:>7.2} s  total {:.3e}  potential {:.2e} kinetic {:.2e} eq {:.2e} lyap {:.2e} scale {:.2e} linear {:.2e}  damping {:.1e}",
        trainer.iterations(),
        trainer.elapsed_s(),
        t.total,
        t.potential,
        t.kinetic,
        t.eq,
        t.lyap,
        t.scale,
        t.linear,
        trainer.damping()
    );
}

/// The check of an underactuated model, as `nidapbc check` prints it.
pub fn check_report(model: &UnderModel) -> UnderCheckReport {
    check(model, &UnderCheckConfig::default_for(&model.plant))
}
