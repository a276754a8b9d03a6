//! The sizes of one evaluation: known at compile time ([`PaperSizes`]) or at run time
//! ([`DynSizes`]), and the one flat buffer holding its vectors.

/// The sizes of one evaluation and the storage of its buffers.
pub trait Sizes: Copy + Send + Sync + std::fmt::Debug {
    /// One flat buffer holding every vector of an evaluation.
    type Buf: AsRef<[f64]> + AsMut<[f64]> + Clone + Send + std::fmt::Debug;
    /// n joints, m points, p = n_theta_d, n_k, n_z.
    fn dims(&self) -> DynSizes;
    /// A zeroed buffer of [`buffer_len`] entries.
    fn buffer(&self) -> Self::Buf;
}

/// The length of the flat buffer of one evaluation.
pub const fn buffer_len(d: DynSizes) -> usize {
    let DynSizes { n, m, p, nk, nz } = d;
    let m2 = 2 * m;
    10 * n + 13 * m2 + m2 * m2 + m + 2 * p + 2 * nk + 2 * nz
}

/// Sizes known at run time (any chain, any number of points), and the sizes of any
/// [`Sizes`] as numbers ([`Sizes::dims`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DynSizes {
    /// Joints.
    pub n: usize,
    /// Feature points.
    pub m: usize,
    /// Dynamic parameters theta_d.
    pub p: usize,
    /// Kinematic parameters theta_k.
    pub nk: usize,
    /// Depth parameters theta_z.
    pub nz: usize,
}

impl std::fmt::Display for DynSizes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let DynSizes { n, m, p, nk, nz } = self;
        write!(f, "n = {n}, m = {m}, p = {p}, n_k = {nk}, n_z = {nz}")
    }
}

impl Sizes for DynSizes {
    type Buf = Vec<f64>;
    #[inline(always)]
    fn dims(&self) -> DynSizes {
        *self
    }
    fn buffer(&self) -> Vec<f64> {
        vec![0.0; buffer_len(*self)]
    }
}

/// The paper's sizes (3 joints, 1 point, 10 theta_d, 6 theta_k, 3 theta_z), fixed at compile
/// time: the buffers live on the stack.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PaperSizes;

pub(super) const PAPER_DIMS: DynSizes = DynSizes {
    n: 3,
    m: 1,
    p: 10,
    nk: 6,
    nz: 3,
};
const PAPER_LEN: usize = buffer_len(PAPER_DIMS);

impl Sizes for PaperSizes {
    type Buf = [f64; PAPER_LEN];
    #[inline(always)]
    fn dims(&self) -> DynSizes {
        PAPER_DIMS
    }
    #[inline(always)]
    fn buffer(&self) -> [f64; PAPER_LEN] {
        [0.0; PAPER_LEN]
    }
}
