//! The sampled-data loop's map over one window (rust/loops/monodromy.rs): its plant step is
//! one RK4 step of the linear system, its window is where the camera's schedule repeats, and
//! pieces of the wrong shape are refused by name. The map itself is checked from Python
//! against the hold's period map and with theta_d propagated in full (tests/test_loop_model.py).

use avservo::algebra::error::Error;
use avservo::loops::monodromy::{
    monodromy, rk4_transition, window, CameraTiming, Pieces, Schedule,
};
use nalgebra::{DMatrix, DVector};

#[test]
fn the_rk4_transition_is_one_rk4_step_of_the_linear_system() {
    let a = DMatrix::from_fn(4, 4, |i, j| ((i * 7 + j * 3) % 5) as f64 * 0.3 - 0.6);
    let b = DMatrix::from_fn(4, 2, |i, j| ((i + 2 * j) % 3) as f64 * 0.5 - 0.4);
    let x = DVector::from_vec(vec![0.3, -1.2, 0.7, 2.0]);
    let u = DVector::from_vec(vec![-0.5, 1.1]);
    let h = 0.07;
    let f = |y: &DVector<f64>| &a * y + &b * &u;
    let k1 = f(&x);
    let k2 = f(&(&x + &k1 * (0.5 * h)));
    let k3 = f(&(&x + &k2 * (0.5 * h)));
    let k4 = f(&(&x + &k3 * h));
    let step = &x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    let (p, g) = rk4_transition(&a, &b, h);
    let got = p * &x + g * &u;
    assert!((got - step).amax() <= 1e-12);
}

#[test]
fn the_window_is_where_the_camera_schedule_repeats() {
    for (rate, want) in [
        (1000.0, 1),
        (250.0, 4),
        (60.0, 50),
        (30.0, 100),
        (90.0, 100),
    ] {
        assert_eq!(window(1e-3, rate), want, "{rate} frames/s");
    }
}

#[test]
fn pieces_of_the_wrong_shape_are_refused_by_name() {
    let (n, m2) = (2, 2);
    let z = |r, c| DMatrix::<f64>::zeros(r, c);
    let (ap, bp, hx, p_hat) = (z(2 * n, 2 * n), z(2 * n, n), z(m2, n), z(m2, n));
    let g = z(n + 3, 2 * n + 2 * m2 + 2); // theta has 3 entries: one column short
    let p = Pieces {
        sizes: (n, 1, 1, 1),
        ap: &ap,
        bp: &bp,
        g: &g,
        hx: &hx,
        hxd_q: &hx,
        hxd_qd: &hx,
        p_hat: &p_hat,
    };
    let s = Schedule {
        period: 1e-3,
        substeps: 1,
        camera: None,
        encoder_cutoff_hz: None,
        predict: false,
        image_gain: 1.0,
    };
    match monodromy(&p, &s) {
        Err(Error::Config { field, .. }) => assert_eq!(field, "g"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("a g of the wrong shape was accepted"),
    }
    // a camera whose latency never ends (or holds more frames than a window) is refused
    let g = z(n + 3, 2 * n + 2 * m2 + 3);
    let p = Pieces { g: &g, ..p };
    for latency in [f64::INFINITY, f64::NAN, 1e9] {
        let s = Schedule {
            camera: Some(CameraTiming {
                rate_hz: 60.0,
                latency,
                velocity_cutoff_hz: 15.0,
            }),
            ..s
        };
        match monodromy(&p, &s) {
            Err(Error::Config { field, .. }) => assert_eq!(field, "camera"),
            Err(e) => panic!("wrong error: {e}"),
            Ok(_) => panic!("a latency of {latency} s was accepted"),
        }
    }
}
