//! The deployment's streams, declared once: each one's name (its iceoryx2 service is
//! `ramp/<deployment>/<name>`, and a report counts it by that name), its message type, who
//! publishes and who subscribes, its channel in `recording.mcap` and the live view with that
//! channel's protobuf schema, and its slot in a joined cycle. `transport` names its services from
//! it, the monitor its channels, schemas and sequence checks; `clients/python/ramp.py` is tested
//! against it (and against [`crate::layout`]) field by field.
//!
//! Adding a stream is this declaration with its [`OnStream`] line (and its message type in this
//! crate), its producer and its consumer: docs/design.md §11 lists the files.

/// One stream of a deployment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stream {
    /// The service's last name segment, and the stream's name in reports.
    pub name: &'static str,
    /// The message type (its name in this crate and in [`crate::layout`]).
    pub message: &'static str,
    /// Who publishes it.
    pub from: &'static str,
    /// Who subscribes.
    pub to: &'static [&'static str],
    /// Its channel in `recording.mcap` and the live view.
    pub topic: &'static str,
    /// That channel's protobuf message (`proto/ramp.proto`), which is its schema name.
    pub schema: &'static str,
    /// The most messages a subscriber may keep queued (the service's
    /// `subscriber_max_buffer_size`; each subscriber picks its own depth up to it).
    pub buffer: usize,
}

/// The subscriber buffer a cycle stream allows: a second of cycles.
pub const CYCLE_BUFFER: usize = 1024;

/// A message type that travels on one declared stream: the type names its stream, so a port
/// is opened by type alone (`transport::deployment::pubsub::<Sample>`).
pub trait OnStream {
    const STREAM: Stream;
}

/// plant → controller, monitor: what the plant measured at t_k.
pub const SAMPLES: Stream = Stream {
    name: "samples",
    message: "Sample",
    from: "plant",
    to: &["controller", "monitor"],
    topic: "/ramp/samples",
    schema: "ramp.Sample",
    buffer: CYCLE_BUFFER,
};

/// controller → plant, monitor: the torque for sample k.
pub const COMMANDS: Stream = Stream {
    name: "commands",
    message: "Command",
    from: "controller",
    to: &["plant", "monitor"],
    topic: "/ramp/commands",
    schema: "ramp.Command",
    buffer: CYCLE_BUFFER,
};

/// controller → monitor: what the controller computed for sample k.
pub const TELEMETRY: Stream = Stream {
    name: "telemetry",
    message: "Telemetry",
    from: "controller",
    to: &["monitor"],
    topic: "/ramp/telemetry",
    schema: "ramp.Telemetry",
    buffer: CYCLE_BUFFER,
};

/// plant → monitor: the simulated state and model at t_k, and when command k arrived.
pub const TRUTH: Stream = Stream {
    name: "truth",
    message: "Truth",
    from: "plant",
    to: &["monitor"],
    topic: "/ramp/truth",
    schema: "ramp.Truth",
    buffer: CYCLE_BUFFER,
};

/// controller → monitor: each settings change as installed (its k and TOML).
pub const SETTINGS_CHANGES: Stream = Stream {
    name: "settings_changes",
    message: "SettingsChange",
    from: "controller",
    to: &["monitor"],
    topic: "/ramp/settings_changes",
    schema: "ramp.SettingsChange",
    // a change is 4 KiB and a person or a timeline makes a few a second at most, so a monitor
    // that looks every 5 ms never loses one
    buffer: 16,
};

/// The four streams of every cycle, in the order of a joined cycle's slots and of the
/// monitor's sequence checks (a cycle's sample and command precede its telemetry and truth).
pub const CYCLE: [Stream; 4] = [SAMPLES, COMMANDS, TELEMETRY, TRUTH];

/// Every stream.
pub const ALL: [Stream; 5] = [SAMPLES, COMMANDS, TELEMETRY, TRUTH, SETTINGS_CHANGES];

impl OnStream for crate::Sample {
    const STREAM: Stream = SAMPLES;
}
impl OnStream for crate::Command {
    const STREAM: Stream = COMMANDS;
}
impl OnStream for crate::Telemetry {
    const STREAM: Stream = TELEMETRY;
}
impl OnStream for crate::Truth {
    const STREAM: Stream = TRUTH;
}
impl OnStream for crate::SettingsChange {
    const STREAM: Stream = SETTINGS_CHANGES;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::layouts;
    use std::path::Path;

    #[test]
    fn every_stream_is_one_message_of_the_layout_with_its_own_name_and_topic() {
        let l = layouts();
        for (i, s) in ALL.iter().enumerate() {
            assert!(l.iter().any(|t| t.rust == s.message), "{}", s.message);
            assert_eq!(s.topic, format!("/ramp/{}", s.name));
            assert_eq!(s.schema, format!("ramp.{}", s.message));
            assert!(ALL[..i].iter().all(|o| o.name != s.name));
            assert!(s.buffer >= 1);
        }
        // each message type names its own declaration
        let typed = [
            <crate::Sample as OnStream>::STREAM,
            <crate::Command as OnStream>::STREAM,
            <crate::Telemetry as OnStream>::STREAM,
            <crate::Truth as OnStream>::STREAM,
            <crate::SettingsChange as OnStream>::STREAM,
        ];
        assert_eq!(typed, ALL);
    }

    /// `("name", Class)` pairs and `("field", ...)` names as ramp.py writes them.
    fn quoted_pairs(text: &str) -> Vec<(String, String)> {
        let mut out = Vec::new();
        let mut rest = text;
        while let Some(i) = rest.find("(\"") {
            rest = &rest[i + 2..];
            let Some(j) = rest.find('"') else { break };
            let name = rest[..j].to_string();
            let after = rest[j + 1..].trim_start_matches([',', ' ']);
            let second: String = after
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            out.push((name, second));
            rest = &rest[j + 1..];
        }
        out
    }

    #[test]
    fn the_python_client_reads_the_declared_streams_with_the_layouts_fields() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../clients/python/ramp.py");
        let py = std::fs::read_to_string(&path).unwrap();
        // STREAMS = (("samples", Sample), ...): the four streams of a cycle, in order
        let line = py
            .lines()
            .find(|l| l.starts_with("STREAMS = "))
            .expect("ramp.py: no STREAMS line");
        let want: Vec<(String, String)> = CYCLE
            .iter()
            .map(|s| (s.name.to_string(), s.message.to_string()))
            .collect();
        assert_eq!(quoted_pairs(line), want, "ramp.py's STREAMS");
        let layouts = layouts();
        for s in CYCLE {
            let head = format!("class {}(ctypes.Structure):", s.message);
            let start = py
                .find(&head)
                .unwrap_or_else(|| panic!("ramp.py: no {head}"));
            let body = &py[start..];
            let end = body.find("\n\n\n").unwrap_or(body.len());
            let body = &body[..end];
            let t = layouts.iter().find(|t| t.rust == s.message).unwrap();
            let fields_end = body.find("]\n").unwrap();
            let py_fields: Vec<String> = quoted_pairs(&body[..fields_end])
                .into_iter()
                .map(|(n, _)| n)
                .collect();
            let rust_fields: Vec<String> = t.fields.iter().map(|f| f.name.to_string()).collect();
            assert_eq!(py_fields, rust_fields, "ramp.py {} fields", s.message);
            assert!(
                body.contains(&format!("return \"{}\"", t.type_name)),
                "ramp.py {}: type name is not {}",
                s.message,
                t.type_name
            );
        }
    }

    #[test]
    fn the_pair_reader_reads_names_and_stops_at_the_quote() {
        assert_eq!(
            quoted_pairs(r#"(("a", B), ("c_d", E))"#),
            vec![("a".into(), "B".into()), ("c_d".into(), "E".into())]
        );
        assert_eq!(
            quoted_pairs(r#"("k", U64), ("q", F64 * MAX_JOINTS)"#),
            vec![("k".into(), "U64".into()), ("q".into(), "F64".into())]
        );
    }
}
