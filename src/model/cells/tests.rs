//! Closed forms of the cell machinery (docs/model.md §3.4); the comparison with
//! BLAST-Lite itself is scripts/cells.sh.

use super::aging::{power_step, Aging, Block, CellState};
use super::data::{anode_potential_v, LFP_GR_250AH, NMC811_GRSI_LGMJ1, NMC_LTO_10AH};
use super::*;

fn row(start: f64, drive: f64, charge: f64, idle: f64, socs: [f64; 3], c: f64) -> ScheduleEntry {
    ScheduleEntry {
        id: "g".into(),
        release_s: start,
        start_s: start,
        delay_s: 0.0,
        drive_s: drive,
        charge_s: charge,
        idle_s: idle,
        speed_mps: 1.0,
        c_rate: (charge > 0.0).then_some(c),
        soc_start: socs[0],
        soc_after_tasks: socs[1],
        soc_after_charge: socs[2],
    }
}

#[test]
fn storage_ages_by_the_power_law_one_day_window_at_a_time() {
    // Three days at SOC 0.5: windows of 1441, 1440 and 1437 sample intervals (each after
    // the first starts one sample after the previous end, as in BLAST-Lite), so the
    // calendar state is k·x1^p, then two tangent steps of x2 and x3 days; no cycling.
    let time: Vec<f64> = (0..=4320).map(|j| 60.0 * j as f64).collect();
    let block = Block::new(time, vec![0.5; 4321]);
    let cell = &NMC811_GRSI_LGMJ1;
    let term = &cell.calendar[0];
    let k = term.rate(1.0, 298.15, 0.5);
    let p = term.p;
    let mut state = CellState::NEW;
    Aging::new(cell, 25.0).run_block(&block, &mut state, |_| false);
    let x: [f64; 3] = [1441.0 * 60.0 / 86_400.0, 1.0, 1437.0 * 60.0 / 86_400.0];
    let mut y = k * x[0].powf(p);
    for dx in &x[1..] {
        let x_now = (y / k).powf(1.0 / p);
        y += k * p * x_now.powf(p - 1.0) * dx;
    }
    assert!(
        (state.calendar[0] - y).abs() < 1e-12 * y,
        "{} vs {y}",
        state.calendar[0]
    );
    assert_eq!(state.cycle, 0.0);
    assert!((state.q - (1.0 - y)).abs() < 1e-15);
    assert!((state.days - x.iter().sum::<f64>()).abs() < 1e-12);
    // The published rate at 25 °C, 50 % SOC: 0.0353·e^{−1030/T}·e^{57.7·0.5/T}.
    let by_hand = 0.0353 * (-1030.0f64 / 298.15).exp() * (57.7 * 0.5f64 / 298.15).exp();
    assert!((k - by_hand).abs() < 1e-15);
}

#[test]
fn the_anode_potential_is_the_published_curve() {
    // Safari & Delacourt 2011 at x_a = 0.0085 (SOC 0) and 0.78 (SOC 1), by hand.
    let u = |x: f64| {
        0.6379 + 0.5416 * (-305.5309 * x).exp() + 0.044 * (-(x - 0.1958) / 0.1088).tanh()
            - 0.1978 * ((x - 1.0571) / 0.0854).tanh()
            - 0.6875 * ((x + 0.0117) / 0.0529).tanh()
            - 0.0175 * ((x - 0.5692) / 0.0875).tanh()
    };
    assert_eq!(anode_potential_v(0.0), u(0.0085));
    assert_eq!(anode_potential_v(1.0), u(0.78));
    // Graphite's potential falls as it fills.
    assert!(anode_potential_v(0.1) > anode_potential_v(0.9));
}

#[test]
fn a_cycling_window_sees_its_throughput_depth_and_mean_c_rate() {
    // 0.9 → 0.1 at 0.8 C over 1 h, back up at 0.8 C, twice: 1.6 EFC, DOD 0.8. The
    // window closes at the turning point past 1 EFC (index 180, 1.2 EFC) and the block's
    // end. The C-rate is the trapezoid of the interval rates (all 0.8) over the window's
    // duration: 0.8·(n − 2)/(n − 1) for n samples.
    let mut time = Vec::new();
    let mut soc = Vec::new();
    for j in 0..=240 {
        let phase = (j % 120) as f64 / 60.0;
        time.push(60.0 * j as f64);
        soc.push(if phase <= 1.0 {
            0.9 - 0.8 * phase
        } else {
            0.1 + 0.8 * (phase - 1.0)
        });
    }
    let block = Block::new(time, soc);
    assert_eq!(block.window_ends, vec![180, 240]);
    let cell = &LFP_GR_250AH;
    let mut state = CellState::NEW;
    let mut first = None;
    Aging::new(cell, 25.0).run_block(&block, &mut state, |s| {
        first.get_or_insert(*s);
        false
    });
    let first = first.unwrap();
    assert!((first.efc - 1.2).abs() < 1e-12);
    let c_rate = 0.8 * 179.0 / 180.0;
    let k = cell.cycle.rate(1.0, 298.15, c_rate, 0.8);
    let expected = k * 1.2f64.powf(cell.cycle.p);
    assert!(
        (first.cycle - expected).abs() < 1e-9 * expected,
        "{} vs {expected}",
        first.cycle
    );
    // The second window (samples 181..=240) is rescaled by 1/q about its first sample:
    // its throughput is 0.4 − 0.8/60 EFC of SOC (from 0.1 + 0.8/60 up to 0.9), times 1/q
    // for the swing and q for Ah per nominal Ah.
    let efc_second = state.efc - first.efc;
    let swing = (0.9 - (0.1 + 0.8 / 60.0)) / 2.0;
    assert!((efc_second - swing).abs() < 1e-9, "{efc_second} vs {swing}");
}

#[test]
fn the_horizon_path_and_the_duty_block_follow_the_schedule() {
    // Two groups of 6 h: drive 1 h 0.8 → 0.5, charge 30 min to 0.8, idle 4.5 h.
    let rows = [
        row(0.0, 3600.0, 1800.0, 16_200.0, [0.8, 0.5, 0.8], 0.6),
        row(21_600.0, 3600.0, 1800.0, 16_200.0, [0.8, 0.5, 0.8], 0.6),
    ];
    let path = horizon_path(&rows);
    assert_eq!(path.len(), 7);
    assert_eq!(path[3], (21_600.0, 0.8));
    assert_eq!(path[6], (43_200.0, 0.8));
    // 12 h horizon: repeated twice to reach a day, 1441 samples.
    let (block, repeats) = duty_block(&rows);
    assert_eq!(repeats, 2);
    assert_eq!(block.time_s.len(), 1441);
    // Half-way through the first drive, and the second horizon's first charge.
    assert!((block.soc[30] - 0.65).abs() < 1e-15);
    assert!((block.soc[720 + 75] - (0.5 + 0.3 * 15.0 / 30.0)).abs() < 1e-12);
    assert_eq!(block.soc[1440], 0.8);
}

#[test]
fn a_used_battery_starts_at_its_state_of_health_and_lives_less() {
    let rows = [row(0.0, 3600.0, 1800.0, 16_200.0, [0.8, 0.5, 0.8], 0.6)];
    let (block, repeats) = duty_block(&rows);
    // The LTO cell barely ages (its calendar gain offsets much of its loss: this duty
    // takes it about 30 years to q = 0.995 at 45 °C), so it is aged and ended less deep.
    for (cell, t, q0, q_end) in [
        (&LFP_GR_250AH, 25.0, 0.95, 0.8),
        (&NMC811_GRSI_LGMJ1, 25.0, 0.95, 0.8),
        (&NMC_LTO_10AH, 45.0, 0.995, 0.99),
    ] {
        let used = aged_state(cell, t, &block, q0);
        // It stops at the first window past q0: within one day's fade of it.
        assert!(
            used.q <= q0 && used.q > q0 - 1e-3,
            "{}: {}",
            cell.label,
            used.q
        );
        assert_eq!(used.days, 0.0);
        let max = 100.0 * 365.25;
        let new = project(cell, t, &block, repeats, CellState::NEW, q_end, max);
        let old = project(cell, t, &block, repeats, used, q_end, max);
        assert!(new.life_days < max, "{}", cell.label);
        assert!(old.life_days < new.life_days, "{}", cell.label);
        // An old cell fades more slowly per horizon (the power laws flatten).
        let total = |p: &Projection| p.horizon_cycle + p.horizon_calendar;
        assert!(total(&old) < total(&new), "{}", cell.label);
    }
}

#[test]
fn power_steps_never_move_a_state_without_an_increment() {
    assert_eq!(power_step(0.0, 0.0, f64::NAN, 0.5), 0.0);
    assert_eq!(power_step(0.3, 0.0, f64::NAN, 0.5), 0.0);
}

#[test]
fn out_of_range_names_what_the_tests_did_not_cover() {
    // 0.8 → 0.5 → 0.8 at 0.6 C charge and 0.3 C discharge, 25 °C: the LFP fit was tested at
    // DOD ≥ 0.8 only; the LTO fit at 30–60 °C only; the MJ1 fit covers it all.
    let rows = [row(0.0, 3600.0, 1800.0, 16_200.0, [0.8, 0.5, 0.8], 0.6)];
    let lfp = out_of_range(&LFP_GR_250AH, 25.0, &rows);
    assert_eq!(lfp.len(), 1);
    assert_eq!(lfp[0].quantity, TestedQuantity::Dod);
    assert!((lfp[0].value - 0.3).abs() < 1e-12);
    let lto = out_of_range(&NMC_LTO_10AH, 25.0, &rows);
    assert_eq!(
        lto.iter().map(|o| o.quantity).collect::<Vec<_>>(),
        vec![TestedQuantity::TemperatureC]
    );
    assert!(out_of_range(&NMC811_GRSI_LGMJ1, 25.0, &rows).is_empty());
    // A 2 C charge leaves the LFP fit's 0.65 C.
    let fast = [row(0.0, 3600.0, 540.0, 17_460.0, [0.8, 0.5, 0.8], 2.0)];
    assert!(out_of_range(&LFP_GR_250AH, 25.0, &fast)
        .iter()
        .any(|o| o.quantity == TestedQuantity::ChargeCRate && o.value == 2.0));
}
