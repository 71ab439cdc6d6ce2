//! Exit statuses (DESIGN.md, "Command line contract") and the error that carries one.

/// Exit status: success.
pub const EXIT_OK: u8 = 0;
/// Exit status: the task failed or was refused.
pub const EXIT_FAILED: u8 = 1;
/// Exit status: bad usage or bad input.
pub const EXIT_USAGE: u8 = 2;
/// Exit status: an internal or infrastructure error.
pub const EXIT_INTERNAL: u8 = 3;

/// An error with the exit status it should end the process with.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct Exit {
    /// Exit status.
    pub code: u8,
    /// What to tell the user.
    pub message: String,
}

/// An error that ends the process with the bad-usage status.
pub fn usage(message: impl Into<String>) -> anyhow::Error {
    Exit {
        code: EXIT_USAGE,
        message: message.into(),
    }
    .into()
}

/// An error that ends the process with the internal-error status.
pub fn internal(message: impl Into<String>) -> anyhow::Error {
    Exit {
        code: EXIT_INTERNAL,
        message: message.into(),
    }
    .into()
}

/// An error reply of a planner that knows no such plan is bad input, not an internal
/// failure.
pub fn unknown_plan_is_usage(e: anyhow::Error) -> anyhow::Error {
    if e.to_string().contains("(unknown_plan)") {
        usage(e.to_string())
    } else {
        e
    }
}
