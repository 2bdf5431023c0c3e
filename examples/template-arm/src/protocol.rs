//! The wire format, as pure functions: one request or reply per line of ASCII text.
//!
//! Requests: `ENABLE`, `DISABLE`, `STOP`, `STATE`, `SERVO <q1> <q2> ...` (rad).
//! Replies: `OK`, `STATE <q1> <q2> ...`, `ERR <code> <message>`.

use crate::error::TemplateError;

// doc:begin protocol
/// A request from the client.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// Motors on, ready for set-points.
    Enable,
    /// Motors off.
    Disable,
    /// Come to rest now and leave the set-point stream.
    Stop,
    /// The current joint positions.
    State,
    /// One streaming set-point (rad).
    Servo(Vec<f64>),
}

/// A reply from the controller.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// Done.
    Ok,
    /// Joint positions (rad).
    State(Vec<f64>),
    /// Refused, with the controller's code and message.
    Err(i64, String),
}

impl Request {
    /// The line to send (without the newline).
    pub fn encode(&self) -> String {
        match self {
            Request::Enable => "ENABLE".into(),
            Request::Disable => "DISABLE".into(),
            Request::Stop => "STOP".into(),
            Request::State => "STATE".into(),
            Request::Servo(q) => format!("SERVO {}", join(q)),
        }
    }

    /// Reads a request line; `None` for anything the protocol does not know.
    pub fn parse(line: &str) -> Option<Request> {
        let mut words = line.split_whitespace();
        let request = match words.next()? {
            "ENABLE" => Request::Enable,
            "DISABLE" => Request::Disable,
            "STOP" => Request::Stop,
            "STATE" => Request::State,
            "SERVO" => Request::Servo(numbers(words)?),
            _ => return None,
        };
        Some(request)
    }
}

impl Reply {
    /// The line to send (without the newline).
    pub fn encode(&self) -> String {
        match self {
            Reply::Ok => "OK".into(),
            Reply::State(q) => format!("STATE {}", join(q)),
            Reply::Err(code, message) => format!("ERR {code} {message}"),
        }
    }

    /// Reads a reply line; a line that is not one is an error naming it.
    pub fn parse(line: &str) -> Result<Reply, TemplateError> {
        let bad = || TemplateError::BadReply { line: line.into() };
        let mut words = line.split_whitespace();
        match words.next() {
            Some("OK") => Ok(Reply::Ok),
            Some("STATE") => numbers(words).map(Reply::State).ok_or_else(bad),
            Some("ERR") => {
                let code = words.next().and_then(|c| c.parse().ok()).ok_or_else(bad)?;
                Ok(Reply::Err(code, words.collect::<Vec<_>>().join(" ")))
            }
            _ => Err(bad()),
        }
    }
}

fn join(q: &[f64]) -> String {
    q.iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Finite numbers only: a NaN never crosses the wire.
fn numbers<'a>(words: impl Iterator<Item = &'a str>) -> Option<Vec<f64>> {
    words
        .map(|w| w.parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect()
}
// doc:end protocol

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_and_replies_round_trip_and_garbage_is_named() {
        for r in [
            Request::Enable,
            Request::Disable,
            Request::Stop,
            Request::State,
            Request::Servo(vec![0.5, -1.25]),
        ] {
            assert_eq!(Request::parse(&r.encode()), Some(r));
        }
        for r in [
            Reply::Ok,
            Reply::State(vec![0.1, 0.2]),
            Reply::Err(3, "not enabled".into()),
        ] {
            assert_eq!(Reply::parse(&r.encode()).ok(), Some(r));
        }
        assert_eq!(Request::parse("SERVO 1 NaN"), None);
        assert_eq!(Request::parse("JUMP"), None);
        let e = Reply::parse("STATE 1 x").err().map(|e| e.to_string());
        assert_eq!(e.as_deref(), Some("unexpected reply \"STATE 1 x\""));
    }
}
