//! `loops::interrupt::run_polled`: the caller returns when the body ends (it is woken, not left
//! to its next poll), polls while the body runs, and resumes the body's panic. (No test here
//! requests a stop: the flag is global, and the other tests of this binary run loops.)

use std::cell::Cell;
use std::time::Duration;

use avservo::loops::interrupt::{run_polled, POLL_INTERVAL};

#[test]
fn a_body_that_ends_at_once_wakes_its_caller_before_any_poll() {
    // the caller used to sleep a whole POLL_INTERVAL and poll once before it saw the end
    for _ in 0..20 {
        let polls = Cell::new(0);
        let v = run_polled(
            || {
                polls.set(polls.get() + 1);
                false
            },
            || 7,
        );
        assert_eq!(v, 7);
        assert_eq!(polls.get(), 0);
    }
}

#[test]
fn a_body_that_runs_for_a_while_is_polled_meanwhile() {
    let polls = Cell::new(0);
    run_polled(
        || {
            polls.set(polls.get() + 1);
            false
        },
        || std::thread::sleep(4 * POLL_INTERVAL),
    );
    assert!(polls.get() >= 1, "{} polls", polls.get());
}

#[test]
fn a_panic_of_the_body_is_resumed_in_the_caller() {
    let r = std::panic::catch_unwind(|| {
        run_polled(
            || false,
            || -> u8 {
                std::thread::sleep(Duration::from_millis(1));
                panic!("the body's own")
            },
        )
    });
    let e = r.expect_err("the panic reaches the caller");
    assert_eq!(e.downcast_ref::<&str>(), Some(&"the body's own"));
}
