//! The sensors measured against what they promise (rust/loops/sensors.rs): the camera's pixel noise
//! is zero-mean Gaussian with the configured deviation, independent across points, axes and
//! frames, and reproducible by its seed; quantised pixels and encoder angles lie on their grids;
//! the velocity filter is the documented first-order low-pass (`v <- v + a (d - v)`,
//! `a = 1 - exp(-2 pi f_c T)`: the continuous lag's step response at the samples, its cut-off
//! and its first-order roll-off); and in the sampled loop the controller sees, at each update,
//! the true image at the exposure time the configured latency earlier, on the plant's grid.

use avservo::algebra::filter::DifferenceFilter;
use avservo::loops::sampled::{SampledRecord, SampledSim};
use avservo::loops::sensors::{CameraModel, CameraState, EncoderState, Encoders, RealCamera, Rng};
use avservo::plants::plant::{Plant, PlantModel};
use avservo::Scenario;
use nalgebra::Complex;
use std::f64::consts::PI;

use crate::common::sampled::{sampling, Hold};

fn camera(
    rate_hz: f64,
    latency: f64,
    noise_px: f64,
    quantization_px: f64,
    cutoff_hz: f64,
) -> RealCamera {
    RealCamera {
        rate_hz,
        latency,
        noise_px,
        quantization_px,
        velocity: DifferenceFilter { cutoff_hz },
    }
}

/// The frames a camera of zero latency delivers of an image `x(t)` (2m coordinates), one per
/// frame time `k / rate` for k in 0..n, after priming it with `x(0)`: each frame read right
/// after its exposure, with its velocity estimate.
fn delivered(
    model: RealCamera,
    m: usize,
    n: usize,
    seed: u64,
    x: impl Fn(f64) -> Vec<f64>,
) -> Vec<(Vec<f64>, Vec<f64>)> {
    assert_eq!(model.latency, 0.0);
    let rate = model.rate_hz;
    let mut cam = CameraState::new(model, m).unwrap();
    let mut rng = Rng::new(seed);
    cam.prime(&x(0.0), &mut rng);
    (0..n)
        .map(|k| {
            let t = k as f64 / rate;
            assert_eq!(cam.next_exposure(), t);
            cam.expose(t, &x(t), &mut rng);
            cam.deliver(t);
            let (y, v) = cam.reading().unwrap();
            (y.to_vec(), v.to_vec())
        })
        .collect()
}

/// The noise of `n` frames of a still image of three points: `noise[k][c]` for frame k and
/// coordinate c (u1, v1, u2, v2, u3, v3).
fn still_noise(sigma: f64, n: usize, seed: u64) -> Vec<Vec<f64>> {
    let x = vec![101.3, -47.9, 12.5, 230.25, -310.0, 0.7];
    let frames = delivered(
        camera(100.0, 0.0, sigma, 0.0, f64::INFINITY),
        3,
        n,
        seed,
        |_| x.clone(),
    );
    frames
        .into_iter()
        .map(|(y, _)| y.iter().zip(&x).map(|(a, b)| a - b).collect())
        .collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let (ma, mb) = (mean(a), mean(b));
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

fn column(noise: &[Vec<f64>], c: usize) -> Vec<f64> {
    noise.iter().map(|r| r[c]).collect()
}

const FRAMES: usize = 20_000;

/// Each coordinate's noise over 20,000 frames: mean within 5 standard errors of zero, standard
/// deviation within 3 % of the configured 0.7 px (its standard error is 0.5 %), the kurtosis of
/// a Gaussian (3, within 0.15) and 68.3 % of the draws within one deviation (within 1.5 %).
#[test]
fn camera_noise_is_zero_mean_gaussian_with_the_configured_deviation() {
    let sigma = 0.7;
    let noise = still_noise(sigma, FRAMES, 11);
    let n = FRAMES as f64;
    for c in 0..6 {
        let v = column(&noise, c);
        let mu = mean(&v);
        let sd = (v.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let kurt = v.iter().map(|x| ((x - mu) / sd).powi(4)).sum::<f64>() / n;
        let within = v.iter().filter(|x| x.abs() <= sigma).count() as f64 / n;
        assert!(
            mu.abs() < 5.0 * sigma / n.sqrt(),
            "coordinate {c}: mean {mu}"
        );
        assert!((sd / sigma - 1.0).abs() < 0.03, "coordinate {c}: std {sd}");
        assert!((kurt - 3.0).abs() < 0.15, "coordinate {c}: kurtosis {kurt}");
        assert!(
            (within - 0.6827).abs() < 0.015,
            "coordinate {c}: {within} within 1 sigma"
        );
    }
}

/// The noise of each coordinate is uncorrelated with every other coordinate of the same frame
/// (other points, the other axis) and with its own value in the next frames: every
/// |correlation| over 20,000 frames below 0.04 (its standard error is 0.007).
#[test]
fn camera_noise_is_independent_across_points_axes_and_frames() {
    let noise = still_noise(0.7, FRAMES, 12);
    let bound = 0.04;
    for a in 0..6 {
        for b in a + 1..6 {
            let r = correlation(&column(&noise, a), &column(&noise, b));
            assert!(
                r.abs() < bound,
                "coordinates {a} and {b} of one frame: correlation {r}"
            );
        }
        let v = column(&noise, a);
        for lag in 1..=3 {
            let r = correlation(&v[..FRAMES - lag], &v[lag..]);
            assert!(
                r.abs() < bound,
                "coordinate {a}, frames {lag} apart: correlation {r}"
            );
        }
        // and across coordinates of successive frames
        for b in 0..6 {
            let r = correlation(&v[..FRAMES - 1], &column(&noise, b)[1..]);
            assert!(
                r.abs() < bound,
                "coordinate {a} and next frame's {b}: correlation {r}"
            );
        }
    }
}

/// The same seed gives the same frames bit for bit; another seed other frames.
#[test]
fn camera_noise_is_reproducible_by_its_seed() {
    let (a, b, c) = (
        still_noise(0.3, 500, 5),
        still_noise(0.3, 500, 5),
        still_noise(0.3, 500, 6),
    );
    let bits = |v: &Vec<Vec<f64>>| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b));
    let same = bits(&a)
        .iter()
        .zip(bits(&c))
        .filter(|(x, y)| **x == *y)
        .count();
    assert_eq!(same, 0, "two seeds share {same} draws");
}

fn on_grid(v: f64, step: f64) -> bool {
    let k = v / step;
    (k - k.round()).abs() < 1e-9
}

/// Quantised pixels are whole multiples of the step, noise and all, and the rounding adds no
/// bias; encoder angles are whole multiples of the resolution and the nearest one to the angle.
#[test]
fn quantised_pixels_and_encoder_angles_lie_on_their_grids() {
    let step = 0.25;
    let x = vec![101.3, -47.9, 12.5, 230.2];
    let frames = delivered(
        camera(100.0, 0.0, 0.4, step, f64::INFINITY),
        2,
        5000,
        3,
        |_| x.clone(),
    );
    for (y, _) in &frames {
        assert!(y.iter().all(|&v| on_grid(v, step)), "{y:?}");
    }
    for c in 0..4 {
        let err = mean(&frames.iter().map(|(y, _)| y[c] - x[c]).collect::<Vec<_>>());
        assert!(
            err.abs() < 5.0 * 0.42 / 5000f64.sqrt(),
            "coordinate {c}: bias {err}"
        );
    }
    // without noise, the nearest grid point
    let frames = delivered(
        camera(100.0, 0.0, 0.0, step, f64::INFINITY),
        2,
        3,
        3,
        |_| x.clone(),
    );
    assert_eq!(frames[2].0, vec![101.25, -48.0, 12.5, 230.25]);

    let res = 2.0 * PI / 4096.0;
    let mut enc = EncoderState::new(
        Encoders {
            resolution: res,
            velocity: DifferenceFilter { cutoff_hz: 50.0 },
        },
        3,
    )
    .unwrap();
    let (mut qm, mut qdm) = ([0.0; 3], [0.0; 3]);
    for k in 0..2000 {
        let t = k as f64 * 1e-3;
        let q = [0.3 * (5.0 * t).sin(), -1.2 + t, 2.0 * t * t];
        enc.read(&q, 1e-3, &mut qm, &mut qdm);
        for i in 0..3 {
            assert!(on_grid(qm[i], res), "joint {i} at {t}: {}", qm[i]);
            assert!(
                (qm[i] - q[i]).abs() <= 0.5 * res * (1.0 + 1e-9),
                "joint {i} at {t}"
            );
        }
    }
}

/// The velocity filter is the first-order lag with time constant `1 / (2 pi f_c)` sampled
/// exactly: a step of the differenced signal (an image, or a joint, starting to move at a
/// constant speed) gives `v_k = v (1 - exp(-2 pi f_c k T))` after k samples, to rounding, for
/// the camera (at its frame rate) and the encoders (at the control rate); an infinite cut-off
/// is the raw difference.
#[test]
fn velocity_filter_step_response_is_the_first_order_lag_at_the_samples() {
    for (rate, fc) in [(250.0, 20.0), (1000.0, 15.0), (60.0, 20.0)] {
        let speed = [40.0, -12.0];
        let ramp = |t: f64| vec![5.0 + speed[0] * t, 7.0 + speed[1] * t];
        let frames = delivered(camera(rate, 0.0, 0.0, 0.0, fc), 1, 60, 1, ramp);
        // frame 0 is exposed at t = 0, where the image has not moved yet: the step starts there
        for (k, (_, v)) in frames.iter().enumerate() {
            let reached = 1.0 - (-2.0 * PI * fc * k as f64 / rate).exp();
            for c in 0..2 {
                let want = speed[c] * reached;
                assert!(
                    (v[c] - want).abs() <= 1e-9 * speed[c].abs(),
                    "{rate} frames/s, f_c {fc} Hz, frame {k}: {} vs {want}",
                    v[c]
                );
            }
        }
    }
    let raw = delivered(camera(100.0, 0.0, 0.0, 0.0, f64::INFINITY), 1, 5, 1, |t| {
        vec![3.0 * t, 0.0]
    });
    assert!((raw[1].1[0] - 3.0).abs() < 1e-12);

    for (period, fc) in [(1e-3, 200.0), (5e-4, 20.0)] {
        let mut enc = EncoderState::new(
            Encoders {
                resolution: 0.0,
                velocity: DifferenceFilter { cutoff_hz: fc },
            },
            1,
        )
        .unwrap();
        let (mut qm, mut qdm) = ([0.0], [0.0]);
        for k in 0..100 {
            // at rest until the first reading, then 2 rad/s
            enc.read(&[0.5 + 2.0 * period * k as f64], period, &mut qm, &mut qdm);
            let want = 2.0 * (1.0 - (-2.0 * PI * fc * period * k as f64).exp());
            assert!(
                (qdm[0] - want).abs() < 1e-9,
                "encoder, {fc} Hz, reading {k}: {}",
                qdm[0]
            );
        }
    }
    assert_eq!(
        DifferenceFilter {
            cutoff_hz: f64::INFINITY
        }
        .factor(1e-3),
        1.0
    );
}

/// The filter's steady response to a sinusoidal image `sin(2 pi f t)` at 1000 frames/s against
/// the documented filter, the first-order low-pass of the true derivative,
/// `H(f) = j w / (1 + j f / f_c)`: from f_c / 4 to 8 f_c within 0.1 % in magnitude and 0.015 rad
/// in phase (the sampling's own error there: below 0.004 % and 0.011 rad), so
/// its cut-off is f_c (|H| / w = 1 / sqrt 2) and it falls off at first order (|H| / w nearly
/// halves from 4 f_c to 8 f_c, by the first order's sqrt(17 / 65) within 0.1 %).
#[test]
fn velocity_filter_frequency_response_is_a_first_order_low_pass_of_the_derivative() {
    let (rate, fc) = (1000.0, 20.0);
    let gain = |f: f64| -> Complex<f64> {
        let w = 2.0 * PI * f;
        let frames = delivered(camera(rate, 0.0, 0.0, 0.0, fc), 1, 4000, 1, |t| {
            vec![(w * t).sin(), 0.0]
        });
        // least squares of v = a sin(w t) + b cos(w t) over the last 2 s (whole periods of every
        // f here): the response is a + j b
        let (mut ss, mut sc, mut cc, mut vs, mut vc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (k, (_, v)) in frames.iter().enumerate().skip(2000) {
            let (s, c) = (w * k as f64 / rate).sin_cos();
            ss += s * s;
            sc += s * c;
            cc += c * c;
            vs += v[0] * s;
            vc += v[0] * c;
        }
        let det = ss * cc - sc * sc;
        Complex::new((vs * cc - vc * sc) / det, (vc * ss - vs * sc) / det)
    };
    let documented = |f: f64| Complex::new(0.0, 2.0 * PI * f) / Complex::new(1.0, f / fc);
    for f in [fc / 4.0, fc / 2.0, fc, 2.0 * fc, 4.0 * fc, 8.0 * fc] {
        let (h, want) = (gain(f), documented(f));
        let (mag, phase) = (h.norm() / want.norm() - 1.0, (h / want).arg());
        assert!(
            mag.abs() < 1e-3,
            "at {f} Hz: |H| {} against {} ({mag:.2e})",
            h.norm(),
            want.norm()
        );
        assert!(
            phase.abs() < 0.015,
            "at {f} Hz: phase {} against {} rad",
            h.arg(),
            want.arg()
        );
    }
    let w = |f: f64| 2.0 * PI * f;
    let at_cutoff = gain(fc).norm() / w(fc);
    assert!(
        (at_cutoff - 0.5f64.sqrt()).abs() < 2e-3,
        "|H(f_c)| / w = {at_cutoff}"
    );
    let slope = (gain(8.0 * fc).norm() / w(8.0 * fc)) / (gain(4.0 * fc).norm() / w(4.0 * fc));
    let first_order = (17.0f64 / 65.0).sqrt(); // sqrt(1 + 4^2) / sqrt(1 + 8^2), about 1/2
    assert!(
        (slope / first_order - 1.0).abs() < 1e-3,
        "first-order roll-off: {slope}"
    );
}

// ------------------------------------------------------------------ latency in the sampled loop

/// The plant's true image at every point of its integration grid (step `h`): a run with an
/// ideal camera, one plant step a period.
fn true_images<P: PlantModel + Clone>(
    plant: &P,
    q0: &[f64],
    qd0: &[f64],
    u: &[f64],
    h: f64,
    duration: f64,
) -> SampledRecord {
    let s = sampling(h, 1, CameraModel::Ideal);
    let out = SampledSim::build(plant.clone(), s, q0, qd0, duration, None)
        .unwrap()
        .run(&mut Hold(u.to_vec()));
    assert!(out.divergence.is_none(), "{:?}", out.divergence);
    out.record
}

/// At control instant `t_j = j T` the controller sees the newest frame k delivered by then:
/// frame k is exposed at the grid point `t_e(k)` nearest `k / rate` (the frames before t = 0
/// at `k / rate`, showing the initial image), after the update of that instant when it falls
/// on one (so at zero latency a frame exposed at `t_j` is seen at `t_{j+1}`), and delivered at
/// `t_e(k) + latency`. Its velocity estimate is the filter over the delivered frames' differences,
/// `v_k = v_{k-1} + a (dx / dt_e - v_{k-1})`, `a = 1 - exp(-2 pi f_c dt_e)`. This test computes
/// both from the true images of a run with an ideal camera on the same plant grid and checks
/// every update of a run with the camera: 0, 1, 2 and 5 frames of latency and one of 1.5
/// frames, frame rates that divide the control rate (250 Hz at 1 kHz) and that divide neither
/// it nor the plant grid (300 Hz at 1 kHz with 2 substeps), a camera as fast as the control
/// loop, on the paper's arm and on a chain of three points.
#[test]
fn the_controller_sees_the_true_image_exposed_the_latency_earlier() {
    let sc = Scenario::paper();
    let paper = Plant {
        robot: sc.robot.clone(),
        camera: sc.camera.clone(),
    };
    let mut cases = 0;
    for (rate, control, substeps, cutoff) in [
        (250.0, 1000.0, 2, f64::INFINITY),
        (300.0, 1000.0, 2, 20.0),
        (1000.0, 1000.0, 1, f64::INFINITY),
    ] {
        for frames in [0.0, 1.0, 1.5, 2.0, 5.0] {
            check_latency(
                &paper,
                sc.q0.as_slice(),
                sc.qd0.as_slice(),
                &[0.0, 60.0, 20.0],
                rate,
                control,
                substeps,
                frames,
                cutoff,
            );
            cases += 1;
        }
    }
    let cs = avservo::runs::chain_scenario::preset("ur5-triangle").unwrap();
    let chain = cs.plant();
    for (rate, frames) in [(250.0, 2.0), (300.0, 5.0), (300.0, 0.0)] {
        check_latency(
            &chain, &cs.q0, &cs.qd0, &[0.0; 6], rate, 1000.0, 2, frames, 15.0,
        );
        cases += 1;
    }
    assert_eq!(cases, 18);
}

#[allow(clippy::too_many_arguments)]
fn check_latency<P: PlantModel + Clone>(
    plant: &P,
    q0: &[f64],
    qd0: &[f64],
    u: &[f64],
    rate: f64,
    control: f64,
    substeps: usize,
    latency_frames: f64,
    cutoff: f64,
) {
    let duration = 0.25;
    let period = 1.0 / control;
    let h = period / substeps as f64;
    let latency = latency_frames / rate;
    let what = format!("{rate} frames/s, {latency_frames} frames late, {control} Hz x {substeps}");
    let cam = CameraModel::Real(camera(rate, latency, 0.0, 0.0, cutoff));
    let out = SampledSim::build(
        plant.clone(),
        sampling(period, substeps, cam),
        q0,
        qd0,
        duration,
        None,
    )
    .unwrap()
    .run(&mut Hold(u.to_vec()));
    assert!(out.divergence.is_none(), "{what}: {:?}", out.divergence);
    let r = &out.record;
    let truth = true_images(plant, q0, qd0, u, h, duration);
    let m2 = r.x_meas.len() / r.rows;
    let x_at = |i: usize| &truth.x[i * m2..(i + 1) * m2];
    // the same plant trajectory on the same grid
    for j in 0..r.rows {
        for c in 0..m2 {
            assert!(
                (r.x[j * m2 + c] - x_at(j * substeps)[c]).abs() < 1e-9,
                "{what}: row {j}"
            );
        }
    }
    // the frames: grid index of exposure, image, velocity estimate
    let x0 = x_at(0).to_vec();
    let mut frames: Vec<(usize, Vec<f64>, Vec<f64>)> = vec![];
    let (mut prev_te, mut prev_x, mut v) = (-1.0 / rate, x0.clone(), vec![0.0; m2]);
    for k in 0.. {
        let i = ((k as f64 / rate) / h - 0.5).ceil() as usize;
        if i >= truth.rows {
            break;
        }
        let te = i as f64 * h;
        let dt = te - prev_te;
        let a = if cutoff.is_infinite() {
            1.0
        } else {
            1.0 - (-2.0 * PI * cutoff * dt).exp()
        };
        let x = x_at(i).to_vec();
        for c in 0..m2 {
            v[c] += a * ((x[c] - prev_x[c]) / dt - v[c]);
        }
        frames.push((i, x.clone(), v.clone()));
        (prev_te, prev_x) = (te, x);
    }
    for j in 0..r.rows {
        let t = j as f64 * period;
        let seen = frames
            .iter()
            .rev()
            .find(|(i, _, _)| *i < j * substeps && *i as f64 * h + latency <= t + 1e-9);
        let (want_x, want_v) = match seen {
            Some((_, x, v)) => (x.clone(), v.clone()),
            None => (x0.clone(), vec![0.0; m2]),
        };
        for c in 0..m2 {
            let (x, xd) = (r.x_meas[j * m2 + c], r.xdot_meas[j * m2 + c]);
            assert!(
                (x - want_x[c]).abs() < 1e-9,
                "{what}: x_meas at t = {t}: {x} vs {}",
                want_x[c]
            );
            assert!(
                (xd - want_v[c]).abs() < 1e-6 * (1.0 + want_v[c].abs()),
                "{what}: xdot_meas at t = {t}: {xd} vs {}",
                want_v[c]
            );
        }
    }
    // the test saw the image move and the latency act
    let moved = (0..m2)
        .map(|c| (x_at(truth.rows - 1)[c] - x0[c]).abs())
        .fold(0.0, f64::max);
    assert!(moved > 1.0, "{what}: the image moved {moved} px");
}
