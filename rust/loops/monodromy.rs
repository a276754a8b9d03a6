//! The sampled-data loop behind its sensors as a linear discrete-time system: its map over one
//! window of control periods (the monodromy of this periodic system), from the pieces of the
//! loop linearised at one state ([`crate::loops::linearise`]).
//!
//! The loop is the one [`crate::loops::sampled`] runs, event for event (the model, its state
//! and its rules are documented with `avservo.design.loop_model`, which calls this): at each
//! control instant the camera delivers the frames whose delivery time has come (a delivered
//! frame replaces the held one and moves the image velocity estimate by
//! `a (Delta x / Delta t_e - v)`, `a = 1 - exp(-2 pi f_c Delta t_e)`), the encoders filter
//! their differences the same way, the controller computes the torque and advances its
//! estimates by one explicit Euler step; the torque is held over the period and the plant
//! takes `substeps` RK4 steps of its linearisation (`sum_k (h A)^k / k!`, k <= 4), a frame
//! being exposed at the grid point nearest `k / rate_hz`.
//!
//! Each quantity of the loop (q, qd, the held frame, ...) is a block of rows: the quantity as
//! a linear function of the state at the window's start. The controller's response is one
//! matrix over the period's stacked measurements, each of its row groups (the torque, each
//! estimate's rates) over the measurements it reads. theta_d, read by the torque alone
//! (`Y_d theta_d` of (20), with the gradient law (21), `-L_d Y_d^T s`, whose rates read no
//! theta_d), is carried as the torque's share `W theta_d` (n rows where theta_d has nd), and
//! theta_d at the window's end is its start plus `T` times its rates' sum.

use nalgebra::DMatrix;

use crate::algebra::error::{Error, Result};

/// The longest window (control periods) searched for a repeating camera schedule; a camera
/// whose schedule does not repeat within it is analysed over this window (an approximation).
pub const MAX_WINDOW: usize = 2000;

/// The loop linearised at one state: the plant's Jacobians `ap` = d[qd, qdd]/d[q, qd] (2n x
/// 2n) and `bp` = d[qd, qdd]/du (2n x n); the controller's `g` = d[u, rates]/d[q, qd, x,
/// xdot, theta] ((n + nt) x (2n + 2 m2 + nt)), with the rows a saturated torque or a depth
/// parameter held on its bound contributes zeroed; the measurement's `hx` = dx/dq, `hxd_q`,
/// `hxd_qd` = dxdot/d[q, qd] (m2 x n each); `p_hat` = Zhat^-1 Jhat (m2 x n), the image
/// prediction's Jacobian; `sizes` (n, nd, nk, nz).
pub struct Pieces<'a> {
    pub sizes: (usize, usize, usize, usize),
    pub ap: &'a DMatrix<f64>,
    pub bp: &'a DMatrix<f64>,
    pub g: &'a DMatrix<f64>,
    pub hx: &'a DMatrix<f64>,
    pub hxd_q: &'a DMatrix<f64>,
    pub hxd_qd: &'a DMatrix<f64>,
    pub p_hat: &'a DMatrix<f64>,
}

/// The camera's timing: frames per second, latency (s, any margin added), the velocity
/// filter's cutoff (Hz; infinite: the plain difference of frames).
#[derive(Clone, Copy, Debug)]
pub struct CameraTiming {
    pub rate_hz: f64,
    pub latency: f64,
    pub velocity_cutoff_hz: f64,
}

/// The loop's schedule: the control period, the plant's substeps per period, the camera
/// (None: the true image at every update), the encoders' velocity cutoff (None: exact joint
/// velocities), whether the controller predicts the image from the encoders
/// (`rust/control/predict.rs`), and the factor on its response to the image (a gain margin).
#[derive(Clone, Copy, Debug)]
pub struct Schedule {
    pub period: f64,
    pub substeps: usize,
    pub camera: Option<CameraTiming>,
    pub encoder_cutoff_hz: Option<f64>,
    pub predict: bool,
    pub image_gain: f64,
}

/// The map over one window: `phi` (dim x dim), the window's length in control periods, the
/// state's blocks `(name, start, end)` in order, and W when theta_d is read through the
/// torque's share `W theta_d` alone (its other directions then keep eigenvalue 1).
pub struct Map {
    pub phi: DMatrix<f64>,
    pub window: usize,
    pub blocks: Vec<(String, usize, usize)>,
    pub theta_d_reader: Option<DMatrix<f64>>,
}

/// One classical RK4 step of `xdot = A x + B u` with u held: `x+ = P x + G u`, exact for the
/// linear system (the stability polynomial of RK4 in `h [[A, B], [0, 0]]`).
pub fn rk4_transition(a: &DMatrix<f64>, b: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (nx, nu) = (b.nrows(), b.ncols());
    let mut z = DMatrix::zeros(nx + nu, nx + nu);
    z.view_mut((0, 0), (nx, nx)).copy_from(&(a * h));
    z.view_mut((0, nx), (nx, nu)).copy_from(&(b * h));
    let mut out = DMatrix::identity(nx + nu, nx + nu);
    let mut term = DMatrix::identity(nx + nu, nx + nu);
    for k in 1..5 {
        term = &term * &z / k as f64;
        out += &term;
    }
    (
        out.view((0, 0), (nx, nx)).into_owned(),
        out.view((0, nx), (nx, nu)).into_owned(),
    )
}

/// The smallest number of control periods after which the camera's schedule on the
/// integration grid repeats (`L T rate` an integer), at most [`MAX_WINDOW`].
pub fn window(period: f64, rate: f64) -> usize {
    for w in 1..=MAX_WINDOW {
        let frames = w as f64 * period * rate;
        if (frames - frames.round()).abs() < 1e-9 * frames.max(1.0) && frames.round() >= 1.0 {
            return w;
        }
    }
    MAX_WINDOW
}

/// The state's blocks, laid out one after another.
struct Layout {
    blocks: Vec<(String, usize, usize)>,
    dim: usize,
}

impl Layout {
    fn add(&mut self, name: String, size: usize) {
        self.blocks.push((name, self.dim, self.dim + size));
        self.dim += size;
    }
}

/// A frame in flight: its exposure and delivery times, the image and (with the prediction)
/// the joint angles at its exposure.
struct Frame {
    te: f64,
    td: f64,
    x: DMatrix<f64>,
    q: Option<DMatrix<f64>>,
}

/// The filter's gain `1 - exp(-2 pi f_c dt)` (1 for an infinite cutoff).
fn filter_gain(cutoff: f64, dt: f64) -> f64 {
    if cutoff.is_infinite() {
        1.0
    } else {
        1.0 - (-2.0 * std::f64::consts::PI * cutoff * dt).exp()
    }
}

fn check_shape(field: &str, m: &DMatrix<f64>, rows: usize, cols: usize) -> Result<()> {
    if m.shape() != (rows, cols) {
        return Err(Error::config(
            field,
            format!("a {rows} x {cols} matrix"),
            format!("{} x {}", m.nrows(), m.ncols()),
        ));
    }
    Ok(())
}

/// A row group of the controller's response (the torque, or one estimate's rates): its rows,
/// the measurements it reads (`used`), its gains over them transposed (`gm_t`, used x rows),
/// and the measurements gathered (`buf`, dim x used).
struct Group {
    rows: std::ops::Range<usize>,
    used: Vec<usize>,
    gm_t: DMatrix<f64>,
    buf: DMatrix<f64>,
}

impl Group {
    /// The measurements this group reads, from `meas` (dim x rows of measurements).
    fn gather(&mut self, meas: &DMatrix<f64>) {
        for (i, &c) in self.used.iter().enumerate() {
            self.buf.column_mut(i).copy_from(&meas.column(c));
        }
    }
}

/// The loop's map over one window (see the module docs).
pub fn monodromy(p: &Pieces<'_>, s: &Schedule) -> Result<Map> {
    let (n, nd, nk, nz) = p.sizes;
    let nt = nd + nk + nz;
    let m2 = p.hx.nrows();
    check_shape("ap", p.ap, 2 * n, 2 * n)?;
    check_shape("bp", p.bp, 2 * n, n)?;
    check_shape("g", p.g, n + nt, 2 * n + 2 * m2 + nt)?;
    check_shape("hx", p.hx, m2, n)?;
    check_shape("hxd_q", p.hxd_q, m2, n)?;
    check_shape("hxd_qd", p.hxd_qd, m2, n)?;
    if s.predict {
        check_shape("p_hat", p.p_hat, m2, n)?;
    }
    if !(s.period > 0.0 && s.period.is_finite()) || s.substeps == 0 {
        return Err(Error::config(
            "period",
            "a positive period and at least one substep",
            format!("{} s, {} substeps", s.period, s.substeps),
        ));
    }
    if let Some(c) = s.camera {
        // at most MAX_WINDOW frames in flight (each is a block of the state)
        let in_flight = (c.latency + s.period) * c.rate_hz;
        let valid = c.rate_hz > 0.0 && c.rate_hz.is_finite() && c.latency >= 0.0;
        if !(valid && in_flight <= MAX_WINDOW as f64) {
            return Err(Error::config(
                "camera",
                format!("a positive frame rate and a latency >= 0 with at most {MAX_WINDOW} frames in flight"),
                format!("{} Hz, {} s", c.rate_hz, c.latency),
            ));
        }
    }
    let period = s.period;
    let sub = s.substeps;
    let h = period / sub as f64;
    let (ph, gh) = rk4_transition(p.ap, p.bp, h);
    // the substeps of a period in one (u is held): ph^sub and sum_i ph^i gh
    let (mut ph_period, mut gh_period) = (ph.clone(), gh.clone());
    for _ in 1..sub {
        gh_period = &ph * &gh_period + &gh;
        ph_period = &ph * &ph_period;
    }
    let predict = s.predict && s.camera.is_some();

    // the state at the window's start, and its blocks
    let mut lay = Layout {
        blocks: Vec::new(),
        dim: 0,
    };
    lay.add("q".into(), n);
    lay.add("qd".into(), n);
    lay.add("theta".into(), nt);
    if s.encoder_cutoff_hz.is_some() {
        lay.add("enc_last".into(), n);
        lay.add("enc_vel".into(), n);
    }
    let (mut rate, mut lat) = (0.0, 0.0);
    let mut in_flight: Vec<(f64, f64)> = Vec::new(); // (exposure, delivery) of frames at t = 0
    let mut held_te = 0.0;
    if let Some(c) = s.camera {
        (rate, lat) = (c.rate_hz, c.latency);
        lay.add("held".into(), m2);
        lay.add("vel".into(), m2);
        let mut j = 1.0;
        loop {
            // the frames exposed before t = 0 (the camera was running), on the grid: in flight
            // at t = 0 unless delivered at -T or earlier
            let te = ((-j / rate - 0.5 * h) / h - 1e-9).ceil() * h;
            if te + lat > -period + 1e-12 || te > -period - 0.5 * h {
                in_flight.insert(0, (te, te + lat));
            } else {
                held_te = te;
                break;
            }
            j += 1.0;
        }
        if predict {
            lay.add("held_q".into(), n);
        }
        for k in 0..in_flight.len() {
            lay.add(format!("frame{k}"), m2);
        }
        if predict {
            for k in 0..in_flight.len() {
                lay.add(format!("frame{k}_q"), n);
            }
        }
    }
    let dim = lay.dim;
    // every quantity is kept transposed, dim x rows (column-major: each of its rows, a linear
    // function of the state at the window's start, is a contiguous column), so that the
    // products read and write whole columns: X A^T for A X
    let start = |name: &str| -> DMatrix<f64> {
        let (a, b) = lay
            .blocks
            .iter()
            .find(|(k, _, _)| k == name)
            .map_or((0, 0), |&(_, a, b)| (a, b));
        let mut m = DMatrix::zeros(dim, b - a);
        for i in 0..b - a {
            m[(a + i, i)] = 1.0;
        }
        m
    };
    let wlen = match s.camera {
        None => 1,
        Some(_) => window(period, rate),
    };
    let (ph_t, gh_t) = (ph.transpose(), gh.transpose());
    let (php_t, ghp_t) = (ph_period.transpose(), gh_period.transpose());
    let (hx_t, hxd_q_t, hxd_qd_t) = (p.hx.transpose(), p.hxd_q.transpose(), p.hxd_qd.transpose());
    let mut qq = DMatrix::zeros(dim, 2 * n); // [q, qd]
    qq.columns_mut(0, n).copy_from(&start("q"));
    qq.columns_mut(n, n).copy_from(&start("qd"));
    let theta0 = start("theta");
    let mut th_d = theta0.columns(0, nd).into_owned();
    let mut th = theta0.columns(nd, nt - nd).into_owned(); // [theta_k, theta_z]
    let enc = s.encoder_cutoff_hz.map(|fc| filter_gain(fc, period));
    let (mut last, mut evel) = match enc {
        Some(_) => (Some(start("enc_last")), Some(start("enc_vel"))),
        None => (None, None),
    };
    let (mut held, mut vel, mut held_q) = (None, None, None);
    let mut frames: std::collections::VecDeque<Frame> = Default::default();
    if s.camera.is_some() {
        held = Some(start("held"));
        vel = Some(start("vel"));
        if predict {
            held_q = Some(start("held_q"));
        }
        for (k, &(te, td)) in in_flight.iter().enumerate() {
            frames.push_back(Frame {
                te,
                td,
                x: start(&format!("frame{k}")),
                q: predict.then(|| start(&format!("frame{k}_q"))),
            });
        }
    }
    let fc_cam = s.camera.map_or(f64::INFINITY, |c| c.velocity_cutoff_hz);

    // the controller's response as one matrix over the stacked measurements of each period:
    // [q, qd as measured, x as held, xdot as estimated, theta], and with the image predicted
    // from the encoders (x_p = x_f + P (q - q_e), the control law on P qd, the kinematic and
    // depth laws on the camera's velocity) also the joint angles at the held frame's
    // exposure: [gq + gx P, gqd + gxd_ctl P, gx, -gx P, gxd_adapt, gt] over
    // [q, qd, x_f, q_e, xdot, theta]
    let mut g = p.g.clone();
    g.columns_mut(2 * n, 2 * m2).scale_mut(s.image_gain);
    let (gmat, sizes): (DMatrix<f64>, Vec<usize>) = if predict {
        let gq = g.columns(0, n);
        let gqd = g.columns(n, n);
        let gx = g.columns(2 * n, m2).into_owned();
        let gxd = g.columns(2 * n + m2, m2);
        let gt = g.columns(2 * n + 2 * m2, nt);
        let mut gxd_ctl = gxd.into_owned();
        let mut gxd_adapt = gxd_ctl.clone();
        gxd_ctl.rows_mut(n + nd, nk + nz).fill(0.0);
        gxd_adapt.rows_mut(0, n + nd).fill(0.0);
        let gxp = &gx * p.p_hat;
        let cols = [
            gq + &gxp,
            gqd + &gxd_ctl * p.p_hat,
            gx,
            -gxp,
            gxd_adapt,
            gt.into_owned(),
        ];
        let width: usize = cols.iter().map(|c| c.ncols()).sum();
        let mut m = DMatrix::zeros(n + nt, width);
        let mut at = 0;
        for c in &cols {
            m.columns_mut(at, c.ncols()).copy_from(c);
            at += c.ncols();
        }
        (m, vec![n, n, m2, n, m2, nt])
    } else {
        (g, vec![n, n, m2, m2, nt])
    };
    let mut offs = vec![0];
    for sz in &sizes {
        offs.push(offs.last().copied().unwrap_or(0) + sz);
    }
    let rows_meas = offs[offs.len() - 1];
    let tds = offs[offs.len() - 2]; // theta_d's first row in the measurements
    let carry = nd > 0 && gmat.view((n, tds), (nt, nd)).iter().all(|&v| v == 0.0);
    let mut gm_all = gmat.clone();
    let w_d = carry.then(|| gmat.view((0, tds), (n, nd)).into_owned());
    if carry {
        gm_all.view_mut((0, tds), (n, nd)).fill(0.0);
    }
    // the row groups: the torque, then each estimate's rates, each over its nonzero columns
    // (kept transposed: used x rows)
    let cuts = [0, n, n + nd, n + nd + nk, n + nt];
    let mut groups: Vec<Group> = Vec::new();
    for w in cuts.windows(2) {
        if w[1] > w[0] {
            let used: Vec<usize> = (0..rows_meas)
                .filter(|&c| (w[0]..w[1]).any(|r| gm_all[(r, c)] != 0.0))
                .collect();
            let gm_t =
                DMatrix::from_fn(used.len(), w[1] - w[0], |i, j| gm_all[(w[0] + j, used[i])]);
            let buf = DMatrix::zeros(dim, used.len());
            groups.push(Group {
                rows: w[0]..w[1],
                used,
                gm_t,
                buf,
            });
        }
    }
    // theta_d carried: the torque's share W theta_d, W G_d, theta_d's rates' sum
    let mut carried = None;
    if let Some(w) = &w_d {
        let gd = groups.remove(1);
        let h_d_t = (w * gd.gm_t.transpose()).transpose();
        let share = &th_d * w.transpose();
        let acc = DMatrix::zeros(dim, gd.used.len());
        carried = Some((gd, h_d_t, share, acc));
    }
    let mut meas = DMatrix::zeros(dim, rows_meas);
    if carry {
        meas.columns_mut(tds, nd).copy_from(&th_d); // read by no group
    }
    let mut out = DMatrix::zeros(dim, n + nt);
    let mut u = DMatrix::zeros(dim, n);
    let mut next_frame = 0.0_f64;
    for j in 0..wlen {
        let t = j as f64 * period;
        meas.columns_mut(offs[0], n).copy_from(&qq.columns(0, n));
        if let (Some(hf), Some(vf)) = (&mut held, &mut vel) {
            while frames.front().is_some_and(|f| f.td <= t + 1e-12) {
                let Some(f) = frames.pop_front() else { break };
                let dte = f.te - held_te;
                let a = filter_gain(fc_cam, dte);
                // v + a ((x_f - x_h) / dte - v)
                *vf *= 1.0 - a;
                vf.zip_apply(&f.x, |d, x| *d += a / dte * x);
                vf.zip_apply(&*hf, |d, x| *d -= a / dte * x);
                *hf = f.x;
                held_te = f.te;
                held_q = f.q;
            }
            meas.columns_mut(offs[2], m2).copy_from(&*hf);
            let k = if predict { 4 } else { 3 };
            meas.columns_mut(offs[k], m2).copy_from(&*vf);
        } else {
            let q = qq.columns(0, n);
            let qd = qq.columns(n, n);
            meas.columns_mut(offs[2], m2).gemm(1.0, &q, &hx_t, 0.0);
            let mut xd = meas.columns_mut(offs[3], m2);
            xd.gemm(1.0, &q, &hxd_q_t, 0.0);
            xd.gemm(1.0, &qd, &hxd_qd_t, 1.0);
        }
        if let (Some(a), Some(l), Some(v)) = (enc, &mut last, &mut evel) {
            // v + a ((q - q_last) / T - v)
            let q = qq.columns(0, n);
            *v *= 1.0 - a;
            v.zip_apply(&q, |d, x| *d += a / period * x);
            v.zip_apply(&*l, |d, x| *d -= a / period * x);
            l.copy_from(&q);
            meas.columns_mut(offs[1], n).copy_from(&*v);
        } else {
            meas.columns_mut(offs[1], n).copy_from(&qq.columns(n, n));
        }
        if predict {
            if let Some(hq) = &held_q {
                meas.columns_mut(offs[3], n).copy_from(hq);
            }
        }
        if !carry {
            meas.columns_mut(tds, nd).copy_from(&th_d);
        }
        meas.columns_mut(tds + nd, nt - nd).copy_from(&th);
        for gr in &mut groups {
            gr.gather(&meas);
            out.columns_mut(gr.rows.start, gr.rows.len())
                .gemm(1.0, &gr.buf, &gr.gm_t, 0.0);
        }
        u.copy_from(&out.columns(0, n));
        if let Some((gd, h_d_t, share, acc)) = &mut carried {
            gd.gather(&meas);
            u += &*share;
            share.gemm(period, &gd.buf, h_d_t, 1.0);
            *acc += &gd.buf;
        } else {
            th_d.zip_apply(&out.columns(n, nd), |d, x| *d += period * x);
        }
        th.zip_apply(&out.columns(n + nd, nt - nd), |d, x| *d += period * x);
        if s.camera.is_none() || next_frame / rate > t + (sub as f64 - 0.5) * h {
            qq = &qq * &php_t + &u * &ghp_t; // no frame exposed in this period
            continue;
        }
        for i in 0..sub {
            let ts = t + i as f64 * h;
            while next_frame / rate <= ts + 0.5 * h {
                let qn = qq.columns(0, n).into_owned();
                frames.push_back(Frame {
                    te: ts,
                    td: ts + lat,
                    x: &qn * &hx_t,
                    q: predict.then_some(qn),
                });
                next_frame += 1.0;
            }
            qq = &qq * &ph_t + &u * &gh_t;
        }
    }
    if let Some((gd, _, _, acc)) = &carried {
        th_d.gemm(period, acc, &gd.gm_t, 1.0);
    }
    // the state at the window's end, in the start's layout (times shifted by the window)
    let mut cols: Vec<DMatrix<f64>> = vec![qq, th_d, th];
    if let (Some(l), Some(v)) = (last, evel) {
        cols.push(l);
        cols.push(v);
    }
    if let (Some(hf), Some(vf)) = (held, vel) {
        let want = in_flight.len();
        let mut got: Vec<DMatrix<f64>> = Vec::new();
        let mut got_q: Vec<DMatrix<f64>> = Vec::new();
        for f in frames {
            got.push(f.x);
            if let Some(q) = f.q {
                got_q.push(q);
            }
        }
        // a schedule that does not repeat exactly: pad with the held frame
        while got.len() < want {
            got.insert(0, hf.clone());
        }
        if let Some(hq) = &held_q {
            while got_q.len() < want {
                got_q.insert(0, hq.clone());
            }
        }
        cols.push(hf);
        cols.push(vf);
        if let Some(hq) = held_q {
            cols.push(hq);
        }
        let skip = got.len() - want;
        cols.extend(got.into_iter().skip(skip));
        if predict {
            let skip = got_q.len() - want;
            cols.extend(got_q.into_iter().skip(skip));
        }
    }
    let mut phi = DMatrix::zeros(dim, dim);
    let mut at = 0;
    for c in &cols {
        let k = c.ncols().min(dim - at);
        phi.view_mut((at, 0), (k, dim))
            .tr_copy_from(&c.columns(0, k));
        at += k;
    }
    debug_assert_eq!(at, dim);
    Ok(Map {
        phi,
        window: wlen,
        blocks: lay.blocks,
        theta_d_reader: w_d,
    })
}
