//! The XML `infoNode` of an AEDAT4 header: the streams a file holds.
//!
//! ```xml
//! <dv version="2.0">
//!     <node name="outInfo" path="/mainloop/Recorder/outInfo/">
//!         <node name="0" path="/mainloop/Recorder/outInfo/0/">
//!             <attr key="compression" type="string">LZ4</attr>
//!             <attr key="typeIdentifier" type="string">EVTS</attr>
//!             <node name="info" path="/mainloop/Recorder/outInfo/0/info/">
//!                 <attr key="sizeX" type="int">346</attr>
//!                 <attr key="sizeY" type="int">260</attr>
//!                 …
//! ```
//!
//! Only what decoding needs is read: per stream `<node>` under `outInfo`, its id (the node
//! name), `typeIdentifier`, `originalOutputName`, and `sizeX`/`sizeY`/`source` of its `info`
//! node.

use crate::event::SensorSize;

/// One stream of an AEDAT4 file.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct StreamInfo {
    /// The id packets carry.
    pub id: i32,
    /// The flatbuffer type: `EVTS`, `IMUS`, `TRIG`, `FRME`, …
    pub type_identifier: String,
    /// The output's name in the recording module (`events`, `imu`, …).
    pub name: String,
    /// The camera it came from (`source`).
    pub source: String,
    /// `sizeX` × `sizeY`, if given.
    pub sensor: Option<SensorSize>,
}

fn unescape(s: &str) -> String {
    s.replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The value of `name="…"` in a tag's text.
fn attribute<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!("{name}=\"");
    let start = tag.find(&key)? + key.len();
    let end = tag[start..].find('"')? + start;
    Some(&tag[start..end])
}

/// The streams described by `xml`, in document order.
pub fn parse_streams(xml: &str) -> Vec<StreamInfo> {
    let mut streams: Vec<StreamInfo> = Vec::new();
    let mut size: Vec<(Option<u16>, Option<u16>)> = Vec::new();
    let mut path: Vec<String> = Vec::new();
    let mut rest = xml;
    while let Some(lt) = rest.find('<') {
        rest = &rest[lt..];
        let Some(gt) = rest.find('>') else { break };
        let tag = &rest[1..gt];
        let after = &rest[gt + 1..];
        if let Some(t) = tag.strip_prefix("node") {
            path.push(attribute(t, "name").unwrap_or("").to_string());
            if t.trim_end().ends_with('/') {
                path.pop();
            }
            if path.len() == 2 && path[0] == "outInfo" {
                if let Ok(id) = path[1].parse::<i32>() {
                    streams.push(StreamInfo {
                        id,
                        ..StreamInfo::default()
                    });
                    size.push((None, None));
                }
            }
        } else if tag.starts_with("/node") {
            path.pop();
        } else if let Some(t) = tag.strip_prefix("attr") {
            let key = attribute(t, "key").unwrap_or("");
            let end = after.find("</attr>").unwrap_or(0);
            let value = unescape(after[..end].trim());
            let in_stream = path.len() >= 2 && path[0] == "outInfo";
            let owner = streams
                .last_mut()
                .filter(|s| in_stream && path[1] == s.id.to_string());
            if let (Some(s), Some(sz)) = (owner, size.last_mut()) {
                match (path.len(), key) {
                    (2, "typeIdentifier") => s.type_identifier = value,
                    (2, "originalOutputName") => s.name = value,
                    (3, "source") if path[2] == "info" => s.source = value,
                    (3, "sizeX") if path[2] == "info" => sz.0 = value.parse().ok(),
                    (3, "sizeY") if path[2] == "info" => sz.1 = value.parse().ok(),
                    _ => {}
                }
            }
        }
        rest = after;
    }
    for (s, (w, h)) in streams.iter_mut().zip(size) {
        if let (Some(w), Some(h)) = (w, h) {
            s.sensor = SensorSize::new(w, h);
        }
    }
    streams
}

/// The XML for `streams`, as dv-processing writes it. `compression` is the attribute's text
/// (`NONE`, `LZ4`, `ZSTD`).
pub fn write_streams(streams: &[StreamInfo], compression: &str) -> String {
    let root = "/mainloop/Recorder/outInfo/";
    let mut x = format!("<dv version=\"2.0\">\n    <node name=\"outInfo\" path=\"{root}\">\n");
    for s in streams {
        let description = match s.type_identifier.as_str() {
            "EVTS" => "Array of events (polarity ON/OFF).",
            "IMUS" => "Inertial Measurement Unit data samples.",
            "TRIG" => "External triggers and special signals.",
            _ => "",
        };
        let id = s.id;
        x += &format!("        <node name=\"{id}\" path=\"{root}{id}/\">\n");
        for (k, v) in [
            ("compression", compression),
            ("originalModuleName", "evstream"),
            ("originalOutputName", s.name.as_str()),
            ("typeDescription", description),
            ("typeIdentifier", s.type_identifier.as_str()),
        ] {
            x += &format!(
                "            <attr key=\"{k}\" type=\"string\">{}</attr>\n",
                escape(v)
            );
        }
        x += &format!("            <node name=\"info\" path=\"{root}{id}/info/\">\n");
        if let Some(sensor) = s.sensor {
            x += &format!(
                "                <attr key=\"sizeX\" type=\"int\">{}</attr>\n",
                sensor.width()
            );
            x += &format!(
                "                <attr key=\"sizeY\" type=\"int\">{}</attr>\n",
                sensor.height()
            );
        }
        x += &format!(
            "                <attr key=\"source\" type=\"string\">{}</attr>\n",
            escape(&s.source)
        );
        x += "                <attr key=\"tsOffset\" type=\"long\">0</attr>\n";
        x += "            </node>\n        </node>\n";
    }
    x += "    </node>\n</dv>\n";
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_what_it_writes_and_a_dv_description() {
        let streams = vec![
            StreamInfo {
                id: 0,
                type_identifier: "EVTS".into(),
                name: "events".into(),
                source: "DAVIS346_<1>".into(),
                sensor: SensorSize::new(346, 260),
            },
            StreamInfo {
                id: 1,
                type_identifier: "IMUS".into(),
                name: "imu".into(),
                source: "DAVIS346_<1>".into(),
                sensor: None,
            },
        ];
        let xml = write_streams(&streams, "LZ4");
        assert_eq!(parse_streams(&xml), streams);
        let dv = r#"<dv version="2.0"><node name="outInfo" path="/x/"><node name="3" path="/x/3/">
            <attr key="typeIdentifier" type="string">TRIG</attr><node name="info" path="/x/3/info/">
            <attr key="sizeX" type="int">9</attr></node></node></node></dv>"#;
        let s = parse_streams(dv);
        assert_eq!(s.len(), 1);
        assert_eq!(
            (s[0].id, s[0].type_identifier.as_str(), s[0].sensor),
            (3, "TRIG", None)
        );
        assert!(parse_streams("<<<>node name=\"").is_empty());
    }
}
