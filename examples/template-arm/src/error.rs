//! The backend's own error and how it maps into `fastumi_core::Error`.

use fastumi_core::{Error, ErrorKind};

// doc:begin error
/// What can go wrong talking to the controller.
#[derive(Debug, thiserror::Error)]
pub enum TemplateError {
    /// The controller sent a line that is not a reply of the protocol.
    #[error("unexpected reply {line:?}")]
    BadReply {
        /// The line as received.
        line: String,
    },
    /// The controller refused a command with an error code.
    #[error("controller error {code}: {message}")]
    Refused {
        /// The controller's code.
        code: i64,
        /// Its message.
        message: String,
    },
}

impl From<TemplateError> for Error {
    fn from(e: TemplateError) -> Self {
        match e {
            TemplateError::BadReply { .. } => Error::backend(ErrorKind::Protocol, "template", e),
            TemplateError::Refused { code, message } => Error::DeviceFault {
                device: "template controller".into(),
                code,
                meaning: message,
            },
        }
    }
}
// doc:end error
