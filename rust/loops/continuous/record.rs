//! The recorded arrays of a run: their layout, the rows, and the outcome of a run.

use crate::algebra::error::{Cause, Error, Result};
use crate::control::tracker::MultiEstimates;

/// Index ranges of the closed-loop state `[q, qd, theta_d, theta_k, theta_z]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub n: usize,
    pub nd: usize,
    pub nk: usize,
    pub nz: usize,
}

impl Layout {
    pub fn len(&self) -> usize {
        2 * self.n + self.nd + self.nk + self.nz
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    pub fn td(&self) -> std::ops::Range<usize> {
        2 * self.n..2 * self.n + self.nd
    }
    pub fn tk(&self) -> std::ops::Range<usize> {
        let a = 2 * self.n + self.nd;
        a..a + self.nk
    }
    pub fn tz(&self) -> std::ops::Range<usize> {
        let a = 2 * self.n + self.nd + self.nk;
        a..a + self.nz
    }
    /// Checks that a closed-loop state `xs` is finite after a step: q and qd first, then the
    /// estimates; the error names the part that is not.
    #[inline]
    pub fn check_finite(&self, xs: &[f64]) -> std::result::Result<(), Cause> {
        let (joints, estimates) = xs.split_at(2 * self.n);
        if !crate::control::tracker::all_finite(joints) {
            return Err(Cause::NonFiniteState("q, qd"));
        }
        if !crate::control::tracker::all_finite(estimates) {
            return Err(Cause::NonFiniteState("the estimates"));
        }
        Ok(())
    }
    /// The three estimates held in a closed-loop state `xs`.
    pub fn estimates<'a>(&self, xs: &'a [f64]) -> MultiEstimates<'a> {
        MultiEstimates {
            theta_d: &xs[self.td()],
            theta_k: &xs[self.tk()],
            theta_z: &xs[self.tz()],
        }
    }
}

/// The recorded arrays, row-major, one row per recorded step (n joints, m points).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    pub rows: usize,
    pub t: Vec<f64>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    /// Image points and velocities (2m per row), desired points and velocities.
    pub x: Vec<f64>,
    pub xdot: Vec<f64>,
    pub x_d: Vec<f64>,
    pub xd_d: Vec<f64>,
    pub u: Vec<f64>,
    /// True and estimated depths (m per row).
    pub z: Vec<f64>,
    pub z_hat: Vec<f64>,
    /// The sliding vector s (15)/(37).
    pub s: Vec<f64>,
    pub theta_d: Vec<f64>,
    pub theta_k: Vec<f64>,
    pub theta_z: Vec<f64>,
    /// V (26)/(46).
    pub lyapunov: Vec<f64>,
}

impl Record {
    /// An empty record with room for `rows` rows of a run of layout `l` and `m` points. Every
    /// buffer is reserved with `try_reserve_exact`: the system's refusal is an
    /// [`Error::Memory`], not an abort.
    pub fn with_capacity(rows: usize, l: Layout, m: usize) -> Result<Self> {
        use crate::loops::memory::reserve_rows as r;
        let mut c = Record::default();
        r(&mut c.t, rows, 1, "the recorded t")?;
        r(&mut c.q, rows, l.n, "the recorded q")?;
        r(&mut c.qd, rows, l.n, "the recorded qd")?;
        r(&mut c.x, rows, 2 * m, "the recorded x")?;
        r(&mut c.xdot, rows, 2 * m, "the recorded xdot")?;
        r(&mut c.x_d, rows, 2 * m, "the recorded x_d")?;
        r(&mut c.xd_d, rows, 2 * m, "the recorded xd_d")?;
        r(&mut c.u, rows, l.n, "the recorded u")?;
        r(&mut c.z, rows, m, "the recorded z")?;
        r(&mut c.z_hat, rows, m, "the recorded z_hat")?;
        r(&mut c.s, rows, l.n, "the recorded s")?;
        r(&mut c.theta_d, rows, l.nd, "the recorded theta_d")?;
        r(&mut c.theta_k, rows, l.nk, "the recorded theta_k")?;
        r(&mut c.theta_z, rows, l.nz, "the recorded theta_z")?;
        r(&mut c.lyapunov, rows, 1, "the recorded V")?;
        Ok(c)
    }

    /// Appends a row (every loop's one way to record): `s` empty for a controller without a
    /// sliding vector (recorded as NaN, n of them), `theta` the estimates (theta_d, theta_k,
    /// theta_z) used at this instant, `v` V (26)/(46) there.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn push(
        &mut self,
        t: f64,
        q: &[f64],
        qd: &[f64],
        x: &[f64],
        xdot: &[f64],
        x_d: &[f64],
        xd_d: &[f64],
        u: &[f64],
        z: &[f64],
        z_hat: &[f64],
        s: &[f64],
        theta: [&[f64]; 3],
        v: f64,
    ) {
        self.rows += 1;
        self.t.push(t);
        self.q.extend_from_slice(q);
        self.qd.extend_from_slice(qd);
        self.x.extend_from_slice(x);
        self.xdot.extend_from_slice(xdot);
        self.x_d.extend_from_slice(x_d);
        self.xd_d.extend_from_slice(xd_d);
        self.u.extend_from_slice(u);
        self.z.extend_from_slice(z);
        self.z_hat.extend_from_slice(z_hat);
        if s.is_empty() {
            self.s.extend(std::iter::repeat_n(f64::NAN, q.len()));
        } else {
            self.s.extend_from_slice(s);
        }
        self.theta_d.extend_from_slice(theta[0]);
        self.theta_k.extend_from_slice(theta[1]);
        self.theta_z.extend_from_slice(theta[2]);
        self.lyapunov.push(v);
    }
}

/// The result of a run: the record up to the last good step, and the divergence if any.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub record: Record,
    /// `Some(Error::Divergence { .. })` when the run stopped early.
    pub divergence: Option<Error>,
}
