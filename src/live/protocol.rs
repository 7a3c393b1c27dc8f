//! The messages of Foxglove's WebSocket protocol, subprotocol `foxglove.websocket.v1`
//! (<https://github.com/foxglove/ws-protocol/blob/main/docs/spec.md>), that the live
//! server sends and understands: plain functions from values to text or bytes and
//! back, testable without a socket.
//!
//! Server to client: `serverInfo`, `advertise`, `status`, `parameterValues` (JSON
//! text), and the binary `Message Data` (opcode 1: subscription id u32, timestamp
//! u64 in ns, payload) and `Time` (opcode 2: timestamp u64), little-endian.
//! Client to server: `subscribe`, `unsubscribe`, `getParameters`, and every other op
//! of the spec, which the server answers with an error status
//! ([`ClientRequest::Unsupported`]).

use std::collections::BTreeMap;

use base64::Engine;
use serde_json::{Value, json};

/// The WebSocket subprotocol a client must offer.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// What the server can do beyond publishing: read its parameters, and keep the
/// viewer's clock on simulated time.
pub const CAPABILITIES: [&str; 2] = ["parameters", "time"];

/// Level of a `status` message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    /// 0.
    Info = 0,
    /// 1.
    Warning = 1,
    /// 2.
    Error = 2,
}

/// A channel the server advertises.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelSpec {
    /// Its id (unique for the server's life).
    pub id: u32,
    /// Topic, e.g. `/particles`.
    pub topic: String,
    /// Message encoding: `protobuf` or `json`.
    pub encoding: String,
    /// Schema name, e.g. `foxglove.PointCloud`.
    pub schema_name: String,
    /// `protobuf` (a binary `FileDescriptorSet`) or `jsonschema` (UTF-8 text).
    pub schema_encoding: String,
    /// The schema's bytes, as the MCAP recording stores them.
    pub schema: Vec<u8>,
}

impl ChannelSpec {
    /// The advertisement's entry: a binary schema travels as base64, a JSON schema
    /// as its text.
    fn to_json(&self) -> Value {
        let schema = if self.schema_encoding == "protobuf" {
            base64::engine::general_purpose::STANDARD.encode(&self.schema)
        } else {
            String::from_utf8_lossy(&self.schema).into_owned()
        };
        json!({
            "id": self.id,
            "topic": self.topic,
            "encoding": self.encoding,
            "schemaName": self.schema_name,
            "schema": schema,
            "schemaEncoding": self.schema_encoding,
        })
    }
}

/// `serverInfo`, the first message of every connection.
pub fn server_info(name: &str, session_id: &str, metadata: &BTreeMap<String, String>) -> String {
    json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": CAPABILITIES,
        "supportedEncodings": [],
        "metadata": metadata,
        "sessionId": session_id,
    })
    .to_string()
}

/// `advertise` of `channels`.
pub fn advertise(channels: &[ChannelSpec]) -> String {
    let channels: Vec<Value> = channels.iter().map(ChannelSpec::to_json).collect();
    json!({ "op": "advertise", "channels": channels }).to_string()
}

/// `status` at `level`; `id` lets a later message replace it.
pub fn status(level: Level, message: &str, id: Option<&str>) -> String {
    let mut value = json!({ "op": "status", "level": level as u8, "message": message });
    if let Some(id) = id {
        value["id"] = id.into();
    }
    value.to_string()
}

/// A read-only parameter's value from its text in the recording's `parameters`
/// metadata, which holds each scalar as JSON: a number, a boolean or a string as
/// such; anything else as its text.
fn parameter_value(text: &str) -> Value {
    match serde_json::from_str::<Value>(text) {
        Ok(value @ (Value::Number(_) | Value::Bool(_) | Value::String(_))) => value,
        _ => json!(text),
    }
}

/// `parameterValues`: the named parameters (all when `names` is empty), in name
/// order, answering request `id`.
pub fn parameter_values(
    parameters: &BTreeMap<String, String>,
    names: &[String],
    id: Option<&str>,
) -> String {
    let wanted = |name: &String| names.is_empty() || names.contains(name);
    let values: Vec<Value> = parameters
        .iter()
        .filter(|(name, _)| wanted(name))
        .map(|(name, text)| json!({ "name": name, "value": parameter_value(text) }))
        .collect();
    let mut value = json!({ "op": "parameterValues", "parameters": values });
    if let Some(id) = id {
        value["id"] = id.into();
    }
    value.to_string()
}

/// Binary `Message Data` for subscription `subscription` at `time_ns`.
pub fn message_data(subscription: u32, time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut frame = Vec::with_capacity(13 + payload.len());
    frame.push(1);
    frame.extend_from_slice(&subscription.to_le_bytes());
    frame.extend_from_slice(&time_ns.to_le_bytes());
    frame.extend_from_slice(payload);
    frame
}

/// Binary `Time` at `time_ns`.
pub fn time(time_ns: u64) -> Vec<u8> {
    let mut frame = Vec::with_capacity(9);
    frame.push(2);
    frame.extend_from_slice(&time_ns.to_le_bytes());
    frame
}

/// What a client asked for.
#[derive(Clone, Debug, PartialEq)]
pub enum ClientRequest {
    /// `subscribe`: (subscription id, channel id) pairs.
    Subscribe(Vec<(u32, u32)>),
    /// `unsubscribe`: subscription ids.
    Unsubscribe(Vec<u32>),
    /// `getParameters`: names (empty: all) and the request id.
    GetParameters {
        /// Names asked for.
        names: Vec<String>,
        /// The request's id, echoed.
        id: Option<String>,
    },
    /// `setParameters`: refused, the parameters are read-only; the request id.
    SetParameters {
        /// The request's id, echoed.
        id: Option<String>,
    },
    /// An op of the spec (or any other) that this server does not serve.
    Unsupported(String),
}

/// Parses a client's text message. A message that is not JSON, has no `op`, or an
/// op whose fields are malformed is an error, with what is wrong.
pub fn parse_client_text(text: &str) -> Result<ClientRequest, String> {
    let value: Value = serde_json::from_str(text).map_err(|e| format!("not JSON: {e}"))?;
    let op = value
        .get("op")
        .and_then(Value::as_str)
        .ok_or("a message without an `op` string")?;
    let id = || value.get("id").and_then(Value::as_str).map(str::to_owned);
    let u32_of = |v: &Value, field: &str| -> Result<u32, String> {
        v.get(field)
            .and_then(Value::as_u64)
            .and_then(|x| u32::try_from(x).ok())
            .ok_or_else(|| format!("`{op}`: `{field}` must be an unsigned 32-bit integer"))
    };
    let array = |field: &str| -> Result<&Vec<Value>, String> {
        value
            .get(field)
            .and_then(Value::as_array)
            .ok_or_else(|| format!("`{op}`: `{field}` must be an array"))
    };
    match op {
        "subscribe" => array("subscriptions")?
            .iter()
            .map(|s| Ok((u32_of(s, "id")?, u32_of(s, "channelId")?)))
            .collect::<Result<_, String>>()
            .map(ClientRequest::Subscribe),
        "unsubscribe" => array("subscriptionIds")?
            .iter()
            .map(|s| {
                s.as_u64()
                    .and_then(|x| u32::try_from(x).ok())
                    .ok_or_else(|| "`unsubscribe`: subscription ids must be integers".to_owned())
            })
            .collect::<Result<_, String>>()
            .map(ClientRequest::Unsubscribe),
        "getParameters" => {
            let names = array("parameterNames")?
                .iter()
                .map(|n| {
                    n.as_str().map(str::to_owned).ok_or_else(|| {
                        "`getParameters`: parameter names must be strings".to_owned()
                    })
                })
                .collect::<Result<_, String>>()?;
            Ok(ClientRequest::GetParameters { names, id: id() })
        }
        "setParameters" => Ok(ClientRequest::SetParameters { id: id() }),
        other => Ok(ClientRequest::Unsupported(other.to_owned())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_frames_have_the_specified_layout() {
        let frame = message_data(7, 0x0102_0304_0506_0708, b"abc");
        assert_eq!(frame[0], 1);
        assert_eq!(&frame[1..5], &7u32.to_le_bytes());
        assert_eq!(&frame[5..13], &0x0102_0304_0506_0708u64.to_le_bytes());
        assert_eq!(&frame[13..], b"abc");
        assert_eq!(time(5), [2, 5, 0, 0, 0, 0, 0, 0, 0]);
    }

    #[test]
    fn advertisements_carry_binary_schemas_as_base64_and_json_schemas_as_text() {
        let channels = [
            ChannelSpec {
                id: 1,
                topic: "/particles".into(),
                encoding: "protobuf".into(),
                schema_name: "foxglove.PointCloud".into(),
                schema_encoding: "protobuf".into(),
                schema: vec![0, 255, 10],
            },
            ChannelSpec {
                id: 2,
                topic: "/metrics".into(),
                encoding: "json".into(),
                schema_name: "scour.Metrics".into(),
                schema_encoding: "jsonschema".into(),
                schema: br#"{"type":"object"}"#.to_vec(),
            },
        ];
        let value: Value = serde_json::from_str(&advertise(&channels)).unwrap();
        assert_eq!(value["op"], "advertise");
        assert_eq!(value["channels"][0]["schema"], "AP8K");
        assert_eq!(value["channels"][0]["schemaName"], "foxglove.PointCloud");
        assert_eq!(value["channels"][1]["schema"], r#"{"type":"object"}"#);
        assert_eq!(value["channels"][1]["schemaEncoding"], "jsonschema");
    }

    #[test]
    fn parameters_keep_their_json_type() {
        let parameters = BTreeMap::from([
            ("numbers.dt".to_owned(), "5e-5".to_owned()),
            ("name".to_owned(), "\"weir\"".to_owned()),
            ("flag".to_owned(), "true".to_owned()),
            ("points".to_owned(), "[1, 2".to_owned()),
        ]);
        let all: Value =
            serde_json::from_str(&parameter_values(&parameters, &[], Some("q"))).unwrap();
        assert_eq!(all["id"], "q");
        assert_eq!(all["parameters"].as_array().unwrap().len(), 4);
        assert_eq!(all["parameters"][2]["value"], 5e-5);
        assert_eq!(all["parameters"][1]["value"], "weir");
        assert_eq!(all["parameters"][0]["value"], true);
        assert_eq!(all["parameters"][3]["value"], "[1, 2");
        let one: Value =
            serde_json::from_str(&parameter_values(&parameters, &["name".into()], None)).unwrap();
        assert_eq!(one["parameters"].as_array().unwrap().len(), 1);
        assert!(one.get("id").is_none());
    }

    #[test]
    fn client_requests_parse_and_malformed_ones_say_why() {
        assert_eq!(
            parse_client_text(
                r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3},{"id":1,"channelId":1}]}"#
            ),
            Ok(ClientRequest::Subscribe(vec![(0, 3), (1, 1)]))
        );
        assert_eq!(
            parse_client_text(r#"{"op":"unsubscribe","subscriptionIds":[4]}"#),
            Ok(ClientRequest::Unsubscribe(vec![4]))
        );
        assert_eq!(
            parse_client_text(r#"{"op":"getParameters","parameterNames":[],"id":"a"}"#),
            Ok(ClientRequest::GetParameters {
                names: vec![],
                id: Some("a".into())
            })
        );
        assert_eq!(
            parse_client_text(r#"{"op":"setParameters","parameters":[]}"#),
            Ok(ClientRequest::SetParameters { id: None })
        );
        assert_eq!(
            parse_client_text(r#"{"op":"advertise","channels":[]}"#),
            Ok(ClientRequest::Unsupported("advertise".into()))
        );
        for (text, why) in [
            ("{not json", "not JSON"),
            (r#"{"channels":[]}"#, "without an `op`"),
            (
                r#"{"op":"subscribe","subscriptions":[{"id":-1,"channelId":3}]}"#,
                "`id` must be",
            ),
            (r#"{"op":"subscribe"}"#, "`subscriptions` must be an array"),
        ] {
            let error = parse_client_text(text).unwrap_err();
            assert!(error.contains(why), "{text}: {error}");
        }
    }

    #[test]
    fn status_messages_carry_level_and_optional_id() {
        let value: Value = serde_json::from_str(&status(Level::Error, "bad", Some("run"))).unwrap();
        assert_eq!(value["level"], 2);
        assert_eq!(value["id"], "run");
        let value: Value = serde_json::from_str(&status(Level::Info, "ok", None)).unwrap();
        assert_eq!(value["level"], 0);
        assert!(value.get("id").is_none());
    }
}
