//! The engine trains exactly as the trainer does, whatever drives it (in
//! slices, on a thread), and its messages cross the wire unchanged.

use std::time::{Duration, Instant};

use nidapbc_core::design::{Design, ValidDesign};
use nidapbc_core::model::TrainedModel;
use nidapbc_core::plant::System;
use nidapbc_core::train::config::{RobustTraining, TrainConfig};
use nidapbc_core::train::events::PhaseKind;
use nidapbc_core::train::trainer::Trainer;
use nidapbc_session::engine::Engine;
use nidapbc_session::protocol::{
    decode, encode, Command, HelperCommand, Rebuild, Snapshot, WireLossSetup, WireModel, WireSystem,
};
use nidapbc_session::stepped::{Reply, Stepped};
use nidapbc_session::thread::EngineThread;

/// The pendulum's default design on 256 points, Gauss-Newton after 20
/// Adam steps (so that a short run crosses into the sliced iterations).
fn setup() -> (System, Design, TrainConfig) {
    let system = System::pendulum();
    let design = Design::default_for(&system);
    let mut config = TrainConfig::default_for(&system);
    config.points = 256;
    config.schedule.gn_adam_steps = 20;
    (system, design, config)
}

fn rebuild() -> Command {
    let (system, design, config) = setup();
    Command::Rebuild(Box::new(Rebuild {
        system: WireSystem(system),
        design,
        config,
        warm: None,
        running: false,
    }))
}

/// `steps` steps of the trainer itself.
fn direct(steps: u64) -> TrainedModel {
    let (system, design, config) = setup();
    let mut trainer = Trainer::new(ValidDesign::new(system, design).expect("valid"), config);
    trainer.run_steps(steps);
    assert_eq!(
        trainer.phase_kind(),
        PhaseKind::GaussNewton,
        "Gauss–Newton after the warm-up"
    );
    trainer.model()
}

/// The pendulum's default design on 1,024 points, trained until the solved
/// check passes.
fn solved_pendulum() -> TrainedModel {
    let (system, design, mut config) = setup();
    config.points = 1024;
    let mut trainer = Trainer::new(ValidDesign::new(system, design).expect("valid"), config);
    let outcome = nidapbc_core::solve::train_until_solved(
        &mut trainer,
        &nidapbc_core::check::full::CheckConfig::default_for(1),
        nidapbc_core::solve::CheckCadence::default(),
        f64::INFINITY,
        |t| t.gn_iterations() < 300,
    );
    assert!(outcome.passed, "the pendulum solves");
    trainer.model()
}

fn model_of(snapshot: &Snapshot) -> TrainedModel {
    snapshot
        .trainer
        .as_ref()
        .expect("a trainer")
        .model
        .0
        .clone()
}

#[test]
fn train_steps_in_the_smallest_slices_equal_the_trainer() {
    let mut engine = Engine::new();
    engine.handle(rebuild());
    engine.handle(Command::TrainSteps { id: 7, count: 30 });
    let mut completed = Vec::new();
    let mut calls = 0;
    while completed.is_empty() {
        // A budget this small runs one slice per call.
        engine.work(Duration::from_nanos(1), Duration::ZERO);
        completed.extend(engine.snapshot().completed);
        calls += 1;
        assert!(calls < 10_000, "the request never finished");
    }
    assert_eq!(completed, vec![7]);
    assert!(calls > 30, "Gauss-Newton iterations ran in several slices");
    let snapshot = engine.snapshot();
    let status = snapshot.trainer.as_ref().expect("a trainer");
    assert_eq!(status.steps, 30);
    assert!(
        !snapshot.running && !snapshot.training,
        "paused after the steps"
    );
    assert_eq!(model_of(&snapshot), direct(30), "bit-identical weights");
}

#[test]
fn the_thread_trains_what_the_trainer_trains() {
    let thread = EngineThread::<Engine>::spawn().expect("a thread");
    assert!(thread.send(&rebuild()));
    assert!(thread.send(&Command::TrainSteps { id: 1, count: 30 }));
    let start = Instant::now();
    let mut history = Vec::new();
    let last = loop {
        let polled = thread.poll();
        assert!(polled.stopped.is_none());
        let mut done = None;
        for snapshot in polled.snapshots {
            assert_eq!(snapshot.history_from, history.len(), "no history lost");
            history.extend(snapshot.history.iter().cloned());
            if snapshot.completed.contains(&1) {
                done = Some(snapshot);
            }
        }
        if let Some(snapshot) = done {
            break snapshot;
        }
        assert!(start.elapsed() < Duration::from_secs(120), "no answer");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(model_of(&last), direct(30));
    assert_eq!(history.len(), 30, "one history point per step");
}

#[test]
fn messages_cross_the_wire_unchanged_nan_included() {
    let mut engine = Engine::new();
    engine.handle(rebuild());
    engine.handle(Command::SetRunning(true));
    // Train a little, and analyse until a map and a check are there.
    let mut snapshot = Snapshot::default();
    let start = Instant::now();
    while snapshot.map.is_none() || snapshot.metrics.is_none() {
        engine.work(Duration::from_millis(2), Duration::from_millis(20));
        engine.handle(Command::SetRunning(false));
        let next = engine.snapshot();
        if next.map.is_some() || next.metrics.is_some() || snapshot.trainer.is_none() {
            snapshot.map = next.map.clone().or(snapshot.map.take());
            snapshot.metrics = next.metrics.clone().or(snapshot.metrics.take());
            snapshot.trainer = next.trainer.clone();
            snapshot.history.extend(next.history);
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "no map or check"
        );
    }
    // A diverged run's numbers must arrive as they are.
    let status = snapshot.trainer.as_mut().expect("a trainer");
    status.last_terms.total = f64::NAN;
    status.last_terms.lyap = f64::INFINITY;
    let reply = Reply::Snapshot(Box::new(snapshot.clone()));
    let bytes = encode(&reply).expect("encodes");
    let Reply::Snapshot(back) = decode::<Reply<Snapshot>>(&bytes).expect("decodes") else {
        panic!("not a snapshot");
    };
    let back_terms = back.trainer.as_ref().expect("a trainer").last_terms;
    assert!(back_terms.total.is_nan() && back_terms.lyap == f64::INFINITY);
    let mut back = *back;
    let mut expected = snapshot;
    for s in [&mut back, &mut expected] {
        s.trainer.as_mut().expect("a trainer").last_terms.total = 0.0;
    }
    assert_eq!(back, expected, "a snapshot decodes to itself");
    let command = rebuild();
    assert_eq!(
        decode::<Command>(&encode(&command).expect("encodes")),
        Ok(command)
    );
    assert!(decode::<Command>(b"\xff\xff not a command").is_err());
}

/// `steps` steps through the engine with `helpers` helper threads, in
/// pieces of about a millisecond.
fn with_helpers(helpers: usize, steps: u64) -> TrainedModel {
    use nidapbc_session::thread::ThreadHelpers;
    let mut engine = Engine::new();
    engine.handle(rebuild());
    if helpers > 0 {
        engine.set_helpers(Some(Box::new(
            ThreadHelpers::spawn(helpers).expect("threads"),
        )));
    }
    assert_eq!(
        engine.workers(),
        1 + helpers as u32,
        "the engine and its helpers"
    );
    engine.handle(Command::TrainSteps {
        id: 1,
        count: steps,
    });
    let start = Instant::now();
    let mut done = false;
    while !done {
        engine.work(Duration::from_millis(1), Duration::ZERO);
        let snapshot = engine.snapshot();
        assert_eq!(snapshot.error, None, "no helper failed");
        done = snapshot.completed.contains(&1);
        assert!(start.elapsed() < Duration::from_secs(120), "no end");
    }
    let snapshot = engine.snapshot();
    assert_eq!(
        snapshot.trainer.as_ref().expect("a trainer").steps,
        steps,
        "exactly the steps asked for"
    );
    model_of(&snapshot)
}

#[test]
fn helpers_share_the_work_and_change_no_bit() {
    // Past the switch to Gauss-Newton: loss and JᵀJ parts both shared.
    let alone = direct(30);
    for helpers in [0, 1, 2, 3] {
        assert_eq!(with_helpers(helpers, 30), alone, "{helpers} helpers");
    }
}

/// Works (paused: analyses only) until a map newer than `after` arrives.
fn next_map(
    engine: &mut Engine,
    after: Option<&nidapbc_session::analysis::LandscapeMap>,
) -> nidapbc_session::analysis::LandscapeMap {
    let start = Instant::now();
    loop {
        engine.work(Duration::ZERO, Duration::from_millis(20));
        if let Some(map) = engine.snapshot().map {
            if after.is_none_or(|old| *old != map) {
                return map;
            }
        }
        assert!(start.elapsed() < Duration::from_secs(60), "no new map");
    }
}

#[test]
fn a_torque_limit_redraws_the_map_of_the_same_step() {
    let mut engine = Engine::new();
    let (system, design, mut config) = setup();
    config.points = 128;
    engine.handle(Command::Rebuild(Box::new(Rebuild {
        system: WireSystem(system.clone()),
        design,
        config,
        warm: None,
        running: false,
    })));
    let free = next_map(&mut engine, None);
    engine.handle(Command::SetTorqueLimit(Some(0.5)));
    let limited = next_map(&mut engine, Some(&free));
    assert_eq!(limited.at_step, free.at_step, "paused: the same model");
    assert_ne!(
        limited.trajectories, free.trajectories,
        "0.5 N·m changes the runs"
    );
    // The same limit again changes nothing; no limit gives the first runs.
    engine.handle(Command::SetTorqueLimit(Some(0.5)));
    engine.handle(Command::SetTorqueLimit(None));
    let again = next_map(&mut engine, Some(&limited));
    assert_eq!(again.trajectories, free.trajectories);
}

#[test]
fn basins_and_the_region_estimate_arrive_with_the_torque_limit() {
    let mut engine = Engine::new();
    let (system, design, mut config) = setup();
    config.points = 128;
    engine.handle(Command::Rebuild(Box::new(Rebuild {
        system: WireSystem(system),
        design,
        config,
        warm: None,
        running: false,
    })));
    engine.handle(Command::SetTorqueLimit(Some(12.0)));
    engine.handle(Command::SetBasin(true));
    let start = Instant::now();
    let (mut basin, mut region) = (None, None);
    while basin.is_none() || region.is_none() {
        engine.work(Duration::ZERO, Duration::from_millis(20));
        let snapshot = engine.snapshot();
        if let Some(map) = snapshot.map {
            basin = basin.or(map.basin);
        }
        region = region.or(snapshot.region);
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no basins or region"
        );
    }
    let basin = basin.expect("basins");
    let region = region.expect("region");
    // The same computations as the core's, in pieces.
    let model = engine.trainer().expect("a trainer").model();
    let n = model.dof();
    let whole = nidapbc_core::basin::basin_map(
        &model,
        &nidapbc_session::analysis::basin_config(n, (0, 1), Some(12.0)),
    );
    assert_eq!(basin, whole);
    assert_eq!(region.torque_limit, Some(12.0));
    let config = nidapbc_core::region::RegionConfig::default_for(&model, Some(12.0));
    assert_eq!(
        region.report,
        nidapbc_core::region::region_estimate(&model, &config)
    );
    // Without the basin view the maps leave them out.
    engine.handle(Command::SetBasin(false));
    let map = next_map(&mut engine, None);
    assert!(map.basin.is_none());
}

/// Robust training's settings, its model's record and the loss's copies
/// cross the wire unchanged (postcard does not describe itself: a field
/// skipped when empty would shift the ones after it).
#[test]
fn robust_settings_and_plant_copies_cross_the_wire() {
    let (system, design, mut config) = setup();
    config.robust = Some(RobustTraining {
        delta: 0.3,
        variants: 2,
        seed: 1,
        weight: 0.25,
    });
    let trainer = Trainer::new(
        ValidDesign::new(system.clone(), design.clone()).expect("valid"),
        config.clone(),
    );
    let model = trainer.model();
    assert_eq!(model.record.robust, config.robust);
    let command = Command::Rebuild(Box::new(Rebuild {
        system: WireSystem(system),
        design,
        config,
        warm: Some(WireModel(model)),
        running: false,
    }));
    assert_eq!(
        decode::<Command>(&encode(&command).expect("encodes")),
        Ok(command)
    );
    let setup = WireLossSetup::of(trainer.loss_setup());
    assert_eq!(setup.variants.len(), 2);
    let helper = HelperCommand::Setup {
        id: 7,
        setup: Box::new(setup),
    };
    assert_eq!(
        decode::<HelperCommand>(&encode(&helper).expect("encodes")),
        Ok(helper)
    );
}

/// Once solved, the view comes first: after a live check, a new step
/// starts the region estimate before the next check (a model polished on
/// would otherwise start a check at every step and starve the region);
/// before, the check comes first.
#[test]
fn a_solved_model_leaves_the_region_estimate_its_turn() {
    use nidapbc_session::analysis::Analysis;
    use nidapbc_session::slice::Slice;
    let model = direct(24);
    for view_first in [false, true] {
        let mut analysis = Analysis::default();
        analysis.view_first = view_first;
        let start = Instant::now();
        // The check and the region estimate of step 1, then the check of
        // step 2 (its region not due yet).
        while analysis.metrics.as_ref().is_none_or(|m| m.at_step != 1) || analysis.region.is_none()
        {
            analysis.advance(|| model.clone(), 1, Slice::Q1Q2, Duration::from_millis(50));
            assert!(start.elapsed() < Duration::from_secs(120), "no check");
        }
        // A new step, with the region's refresh time past.
        std::thread::sleep(Duration::from_secs_f64(3.1));
        analysis.advance(|| model.clone(), 2, Slice::Q1Q2, Duration::from_micros(1));
        assert_eq!(
            (
                analysis.region_progress().is_some(),
                analysis.metrics_progress().is_some()
            ),
            (view_first, !view_first),
            "view first {view_first}: (region, check) running"
        );
    }
}

/// The robustness sweep waits for a solved model, then runs in pieces
/// within its share and gives the core's sweep; a new request drops it.
#[test]
fn the_robustness_sweep_runs_in_pieces_once_solved() {
    use nidapbc_core::family::AnyModel;
    use nidapbc_core::job::run_to_end;
    use nidapbc_core::robust::config::Digital;
    use nidapbc_core::robust::sweep::SweepJob;
    use nidapbc_session::robustness::{Robustness, RobustnessRequest, ROBUSTNESS_SWEEP};
    let model = direct(24);
    let request = RobustnessRequest {
        digital: Digital::default(),
        torque_limit: Some(20.0),
        draws: 2,
        seed: 3,
    };
    let mut robustness = Robustness::default();
    robustness.set(Some(request.clone()));
    // Not solved: nothing starts, and nothing is left to do.
    robustness.advance(&|| model.clone(), 24, Duration::from_millis(5), false);
    assert!(robustness.progress().is_none() && robustness.latest.is_none());
    assert!(robustness.is_idle(24, false), "an unsolved model waits");
    let start = Instant::now();
    let mut calls = 0;
    while robustness.latest.is_none() {
        robustness.advance(&|| model.clone(), 24, Duration::from_millis(5), true);
        calls += 1;
        assert!(start.elapsed() < Duration::from_secs(120), "no sweep");
    }
    assert!(calls > 1, "in pieces: {calls} calls");
    let live = robustness.latest.clone().expect("a sweep");
    assert_eq!((live.at_step, &live.request), (24, &request));
    let any = AnyModel::Full(Box::new(model));
    let config = request.config_for(&any);
    assert_eq!(
        (config.sweep.as_slice(), config.samples),
        (&ROBUSTNESS_SWEEP[..], 2),
        "the explorer's sweep, the request's draws"
    );
    let whole = run_to_end(SweepJob::new(any, config).expect("a job"));
    assert_eq!(live.report, Ok(whole));
    assert!(robustness.is_idle(24, true), "done for this step");
    // Another request drops the result.
    robustness.set(Some(RobustnessRequest {
        draws: 3,
        ..request
    }));
    assert!(robustness.latest.is_none() && !robustness.is_idle(24, true));
}

/// A design changed while training: the weights at the change are the
/// old design's, so the first live check is of a later step (a check of
/// them would fail and hold back the one that can pass); paused, the
/// check runs on the step there is.
#[test]
fn after_a_design_change_the_first_check_is_of_a_new_step() {
    let mut engine = Engine::new();
    let (system, design, mut config) = setup();
    config.points = 128;
    engine.handle(Command::Rebuild(Box::new(Rebuild {
        system: WireSystem(system),
        design: design.clone(),
        config,
        warm: None,
        running: true,
    })));
    while engine.trainer().expect("a trainer").steps() < 22 {
        engine.work(Duration::from_millis(20), Duration::ZERO);
    }
    let mut changed = design;
    changed.j1[(0, 0)] = 0.8;
    let first_check_after = |engine: &mut Engine, train: Duration| {
        let start = Instant::now();
        loop {
            engine.work(train, Duration::from_millis(20));
            if let Some(check) = engine.snapshot().metrics {
                return check.at_step;
            }
            assert!(start.elapsed() < Duration::from_secs(120), "no check");
        }
    };
    engine.handle(Command::SetDesign(changed.clone()));
    let at_change = engine.trainer().expect("a trainer").steps();
    let checked = first_check_after(&mut engine, Duration::from_millis(5));
    assert!(
        checked > at_change,
        "checked step {checked}, changed at {at_change}"
    );
    // Paused right after a change: the step there is gets its check.
    changed.j1[(0, 0)] = 0.9;
    engine.handle(Command::SetDesign(changed));
    engine.handle(Command::SetRunning(false));
    let paused_at = engine.trainer().expect("a trainer").steps();
    assert_eq!(first_check_after(&mut engine, Duration::ZERO), paused_at);
}

/// An underactuated check report crosses the wire unchanged with the LQR
/// beside a known solution (the cart-pole) and without (the acrobot,
/// whose baseline is the LQR): a field skipped when empty would shift the
/// ones after it, and the page took the trainer worker for dead.
#[test]
fn underactuated_check_reports_cross_the_wire() {
    use nidapbc_core::check::under::{check, UnderCheckConfig, UnderCheckReport};
    use nidapbc_core::plant_file::shipped;
    use nidapbc_core::under::design::UnderDesign;
    use nidapbc_core::under::plant::UnderPlant;
    use nidapbc_core::under::train::{UnderTrainConfig, UnderTrainer};

    for (name, lqr_beside) in [("cart_pole", true), ("acrobot", false)] {
        let plant = UnderPlant::from_file(shipped(name).expect("shipped")).expect("m = 1");
        let design = UnderDesign::default_for(&plant);
        let mut config = UnderTrainConfig::default_for(&design);
        config.points = 16;
        config.network.hidden = vec![4];
        let model = UnderTrainer::new(plant.clone(), design, config)
            .expect("valid")
            .model();
        let mut check_config = UnderCheckConfig {
            basin_grid: 2,
            grid_per_axis: 5,
            ..UnderCheckConfig::default_for(&plant)
        };
        check_config.sim.t_end_s = 0.2;
        let report = check(&model, &check_config);
        assert_eq!(report.lqr_max_real_eig.is_some(), lqr_beside, "{name}");
        let bytes = encode(&report).expect("encodes");
        let back: UnderCheckReport = decode(&bytes).expect("decodes");
        // Bit for bit (NaN included): the same bytes again.
        assert_eq!(encode(&back).expect("encodes"), bytes, "{name}");
        assert_eq!(back.cases.len(), report.cases.len(), "{name}");
    }
}

/// While training, a passing live check stays until a newer one passes:
/// the polish after a pass may cross a bound back and forth (`|∇H_d(x*)|`
/// near its threshold), and the explorer animates the model the check
/// judged; paused, the step there is replaces it. A check past its grid
/// decides (training waits for its runs); a failing grid ends the check
/// without them, and a step is checked once.
#[test]
fn a_passing_live_check_stays_until_a_newer_one_passes() {
    use nidapbc_session::analysis::Analysis;
    use nidapbc_session::slice::Slice;
    let solved = solved_pendulum();
    let unsolved = direct(24);
    let mut analysis = Analysis::default();
    analysis.training = true;
    // Checks `model` as `step` in small slices: whether a check ran, and
    // whether it was ever past its grid (deciding).
    let check = |analysis: &mut Analysis, model: &TrainedModel, step: u64| {
        let (mut ran, mut decided) = (false, false);
        let start = Instant::now();
        loop {
            analysis.advance(
                || model.clone(),
                step,
                Slice::Q1Q2,
                Duration::from_millis(1),
            );
            decided |= analysis.check_deciding();
            if analysis.metrics_progress().is_none() {
                return (ran, decided);
            }
            ran = true;
            assert!(start.elapsed() < Duration::from_secs(120), "no check");
        }
    };
    assert_eq!(check(&mut analysis, &solved, 1), (true, true));
    let first = analysis.metrics.clone().expect("a check");
    assert!(first.at_step == 1 && first.report.passed);
    // A failing newer step is checked (its grid alone), and the pass stays.
    assert_eq!(check(&mut analysis, &unsolved, 2), (true, false));
    assert_eq!(analysis.metrics.as_ref(), Some(&first));
    assert_eq!(check(&mut analysis, &unsolved, 2), (false, false), "once");
    // A newer pass replaces it.
    assert_eq!(check(&mut analysis, &solved, 3), (true, true));
    let newer = analysis.metrics.as_ref().expect("a check");
    assert!(newer.at_step == 3 && newer.report.passed);
    // Paused, the model there is is judged, pass or fail.
    analysis.training = false;
    assert_eq!(check(&mut analysis, &unsolved, 4), (true, false));
    let paused = analysis.metrics.as_ref().expect("a check");
    assert!(paused.at_step == 4 && !paused.report.passed);
}

/// Solved while training polishes on, the map and the region estimate are
/// of the model the passing check judged (the one animated and exported),
/// not of the latest step, and the next live check waits until both are
/// whole: a newer pass restarting them before they reached the screen
/// kept lesson 7's basins from the page for 31 s in one CI run. A newer
/// pass replaces the check shown only with its own view whole.
#[test]
fn solved_the_view_is_of_the_judged_model_and_the_next_check_waits_for_it() {
    use nidapbc_session::analysis::Analysis;
    use nidapbc_session::slice::Slice;
    let solved = solved_pendulum();
    let latest = direct(24);
    let advance = |analysis: &mut Analysis, model: &TrainedModel, step: u64| {
        analysis.advance(
            || model.clone(),
            step,
            Slice::Q1Q2,
            Duration::from_millis(2),
        );
    };
    // The map of the solved model itself (paused, at its step).
    let mut reference = Analysis::default();
    let start = Instant::now();
    while reference.map.is_none() {
        advance(&mut reference, &solved, 1);
        assert!(start.elapsed() < Duration::from_secs(120), "no map");
    }
    let mut analysis = Analysis::default();
    analysis.training = true;
    let start = Instant::now();
    while analysis.metrics.is_none() {
        advance(&mut analysis, &solved, 1);
        assert!(start.elapsed() < Duration::from_secs(120), "no check");
    }
    assert!(analysis.metrics.as_ref().is_some_and(|m| m.report.passed));
    analysis.view_solved();
    // Training moves on (another model at a later step): the view is
    // made of the judged one, and no check starts before it is whole.
    let start = Instant::now();
    while analysis.checked_step() == Some(1) {
        advance(&mut analysis, &latest, 30);
        if analysis.metrics_progress().is_some() {
            let map = analysis.map.as_ref().expect("a map before the check");
            let region = analysis.region.as_ref().expect("a region before the check");
            assert_eq!((map.at_step, region.at_step), (1, 1), "of the judged step");
        }
        assert!(
            start.elapsed() < Duration::from_secs(180),
            "the next check never came"
        );
    }
    let map = analysis.map.as_ref().expect("a map");
    let reference_map = reference.map.as_ref().expect("a map");
    assert_eq!(map.h_d, reference_map.h_d, "the judged model's map");
    assert_eq!(map.trajectories, reference_map.trajectories);
    assert_eq!(
        analysis.checked_step(),
        Some(30),
        "the latest step is checked next"
    );
    // It failed (an unsolved model): the pass shown stays. A newer passing
    // model is shown with its view, never before it.
    let start = Instant::now();
    while analysis.metrics.as_ref().is_some_and(|m| m.at_step == 1) {
        advance(&mut analysis, &solved, 40);
        assert!(
            start.elapsed() < Duration::from_secs(180),
            "the newer pass was never shown"
        );
    }
    let shown = analysis.metrics.as_ref().expect("a check");
    assert!(shown.at_step == 40 && shown.report.passed);
    let map = analysis.map.as_ref().expect("a map");
    let region = analysis.region.as_ref().expect("a region");
    assert_eq!(
        (map.at_step, region.at_step),
        (40, 40),
        "shown with its view"
    );
}

/// No region estimate of a model still training towards its first pass:
/// it would not stay, and its pieces of an untrained model (the runs from
/// every point where `H_d` rises) stalled the training beside them in
/// wasm. Paused, or solved, it comes.
#[test]
fn the_region_estimate_waits_for_a_solved_or_paused_model() {
    use nidapbc_session::analysis::Analysis;
    use nidapbc_session::slice::Slice;
    let model = direct(24);
    let mut analysis = Analysis::default();
    analysis.training = true;
    // One step (a long Gauss–Newton iteration): its check done, the
    // analyses' time would go to the estimate.
    for _ in 0..40 {
        analysis.advance(|| model.clone(), 1, Slice::Q1Q2, Duration::from_millis(5));
        assert!(
            analysis.region_progress().is_none(),
            "no estimate while training"
        );
    }
    assert!(analysis.metrics.is_some(), "the live check ran meanwhile");
    analysis.training = false;
    let start = Instant::now();
    while analysis.region_progress().is_none() {
        analysis.advance(|| model.clone(), 1, Slice::Q1Q2, Duration::from_millis(5));
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "paused, the estimate starts"
        );
    }
}
