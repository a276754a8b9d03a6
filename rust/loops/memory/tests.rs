//! The memory estimate and the recorders' fallible allocations.

use super::*;

#[test]
fn a_refused_reservation_is_an_error_not_an_abort() {
    let mut v: Vec<f64> = Vec::new();
    // more than isize::MAX bytes: try_reserve refuses without asking the system
    let e = reserve_rows(&mut v, usize::MAX / 64, 16, "q").unwrap_err();
    assert!(
        matches!(e, Error::Memory { ref what, .. } if what == "q"),
        "{e}"
    );
    let e = reserve(&mut v, usize::MAX / 8, "t").unwrap_err();
    assert!(matches!(e, Error::Memory { .. }), "{e}");
    assert!(v.capacity() == 0);
    reserve_rows(&mut v, 10, 3, "q").unwrap();
    assert!(v.capacity() >= 30);
}

#[test]
fn the_recorders_turn_a_huge_row_count_into_an_error() {
    let l = crate::loops::continuous::Layout {
        n: 3,
        nd: 10,
        nk: 6,
        nz: 3,
    };
    for rows in [usize::MAX / 4, 1usize << 60] {
        let e = crate::loops::continuous::Record::with_capacity(rows, l, 1).unwrap_err();
        assert!(matches!(e, Error::Memory { .. }), "{e}");
        let e = crate::loops::sampled::SampledRecord::with_capacity(rows, 3, 1, (10, 6, 3))
            .unwrap_err();
        assert!(matches!(e, Error::Memory { .. }), "{e}");
        assert!(e.to_string().contains("out of memory"), "{e}");
    }
    let r = crate::loops::continuous::Record::with_capacity(100, l, 1).unwrap();
    assert!(r.q.capacity() >= 300 && r.lyapunov.capacity() >= 100);
}

#[test]
fn the_estimate_names_the_knob_and_the_limit() {
    assert_eq!(record_bytes(1000.0, 43), 344_000.0);
    assert!(check(1.0, "duration", "a run", "raise record_every").is_ok());
    assert!(check(f64::INFINITY, "duration", "a run", "x").is_err());
    match check(
        1e30,
        "duration",
        "2000001 rows of 43 columns",
        "raise record_every",
    ) {
        Err(Error::Config {
            field,
            expected,
            got,
        }) => {
            assert_eq!(field, "duration");
            assert!(expected.contains("memory limit") && expected.contains("record_every"));
            assert!(got.contains("1000000000000000000000.00 GB") || got.contains("GB"));
        }
        other => panic!("{other:?}"),
    }
}
