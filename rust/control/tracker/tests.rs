//! The tracker's unit tests.

use super::sizes::PAPER_DIMS;
use super::workspace::{carve, offsets};
use super::*;

/// The flat buffer of an evaluation is exactly the vectors [`carve`] cuts from it, one
/// after another, and [`offsets`] points at the ones the workspace's accessors read.
#[test]
fn the_buffer_is_exactly_the_carved_vectors_and_offsets_find_them() {
    let sizes = [
        PAPER_DIMS,
        DynSizes {
            n: 6,
            m: 3,
            p: 46,
            nk: 29,
            nz: 8,
        },
        DynSizes {
            n: 7,
            m: 2,
            p: 1,
            nk: 2,
            nz: 5,
        },
    ];
    for d in sizes {
        let len = buffer_len(d);
        let mut buf = vec![0.0; len];
        let base = buf.as_ptr() as usize;
        let b = carve(&mut buf, d);
        let at = |s: &[f64]| (s.as_ptr() as usize - base) / std::mem::size_of::<f64>();
        let all: [&[f64]; 31] = [
            b.u,
            b.qd_r,
            b.qdd_r,
            b.s,
            b.psi,
            b.psi_dot,
            b.psi_tmp,
            b.q_tmp,
            b.tmp_n,
            b.tmp_n2,
            b.x_d,
            b.dx,
            b.dxd,
            b.xd_d,
            b.xr_d,
            b.xr_dd,
            b.e,
            b.w,
            b.b,
            b.bd,
            b.lam,
            b.lam_d,
            b.a,
            b.cz,
            b.rate_d,
            b.scratch_d,
            b.rate_k,
            b.scratch_k,
            b.rate_z,
            b.scratch_z,
            b.zero,
        ];
        let mut next = 0;
        for v in all {
            assert_eq!(at(v), next, "{d}: the vectors tile the buffer in order");
            next += v.len();
        }
        assert_eq!(next, len, "{d}: the buffer holds nothing else");
        let o = offsets(d);
        let read = [
            (0, all[0]),
            (1, all[1]),
            (2, all[2]),
            (3, all[3]),
            (4, all[10]),
            (5, all[11]),
            (6, all[12]),
            (7, all[24]),
            (8, all[26]),
            (9, all[28]),
            (11, all[13]),
        ];
        for (k, v) in read {
            assert_eq!(o[k], at(v), "{d}: offset {k}");
        }
    }
}
