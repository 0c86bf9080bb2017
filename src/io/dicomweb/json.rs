//! The DICOM JSON model (PS3.18 annex F) as QIDO-RS answers: an array of
//! datasets, each a map from tag ("0020000D") to `{vr, Value: [...]}`.

use serde_json::Value;

/// Tags read from QIDO-RS answers.
pub mod tag {
    pub const STUDY_DATE: &str = "00080020";
    pub const MODALITY: &str = "00080060";
    pub const STUDY_DESCRIPTION: &str = "00081030";
    pub const SERIES_DESCRIPTION: &str = "0008103E";
    pub const PATIENT_NAME: &str = "00100010";
    pub const PATIENT_ID: &str = "00100020";
    pub const STUDY_UID: &str = "0020000D";
    pub const SERIES_UID: &str = "0020000E";
    pub const SOP_INSTANCE_UID: &str = "00080018";
    pub const SERIES_INSTANCES: &str = "00201209";
}

/// The datasets of a QIDO-RS answer (an empty body is no match).
pub fn datasets(body: &[u8]) -> Result<Vec<serde_json::Map<String, Value>>, String> {
    if body.iter().all(u8::is_ascii_whitespace) {
        return Ok(Vec::new());
    }
    let value: Value = serde_json::from_slice(body).map_err(|e| format!("the answer is not valid JSON: {e}"))?;
    let Value::Array(items) = value else {
        return Err("the answer is JSON but not an array of DICOM datasets".to_string());
    };
    items
        .into_iter()
        .map(|item| match item {
            Value::Object(map) => Ok(map),
            _ => Err("the answer's array holds something other than DICOM datasets".to_string()),
        })
        .collect()
}

/// The first value of `tag` as text: strings as they are, person names
/// by their alphabetic form, numbers in decimal; `None` when absent.
pub fn text(dataset: &serde_json::Map<String, Value>, tag: &str) -> Option<String> {
    let first = dataset.get(tag)?.get("Value")?.as_array()?.first()?;
    match first {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) => Some(n.to_string()),
        Value::Object(pn) => pn.get("Alphabetic").and_then(Value::as_str).map(str::to_string),
        _ => None,
    }
}

/// The first value of `tag` as a count (IS is a string in some servers' JSON).
pub fn count(dataset: &serde_json::Map<String, Value>, tag: &str) -> Option<u64> {
    text(dataset, tag)?.trim().parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_of_every_shape_servers_send() {
        let body = br#"[{"00100010": {"vr": "PN", "Value": [{"Alphabetic": "Doe^Jane"}]},
            "0020000D": {"vr": "UI", "Value": ["1.2.3"]},
            "00201209": {"vr": "IS", "Value": [12]},
            "00081030": {"vr": "LO"}}]"#;
        let d = &datasets(body).unwrap()[0];
        assert_eq!(text(d, tag::PATIENT_NAME).as_deref(), Some("Doe^Jane"));
        assert_eq!(text(d, tag::STUDY_UID).as_deref(), Some("1.2.3"));
        assert_eq!(count(d, tag::SERIES_INSTANCES), Some(12));
        assert_eq!(text(d, tag::STUDY_DESCRIPTION), None);
        let as_string = br#"[{"00201209": {"vr": "IS", "Value": ["7"]}}]"#;
        assert_eq!(count(&datasets(as_string).unwrap()[0], tag::SERIES_INSTANCES), Some(7));
    }

    #[test]
    fn malformed_answers_are_refused() {
        assert!(datasets(b"[{\"0020000D\": ").unwrap_err().contains("not valid JSON"));
        assert!(datasets(b"{\"a\": 1}").unwrap_err().contains("not an array"));
        assert!(datasets(b"[1, 2]").is_err());
        assert_eq!(datasets(b"  ").unwrap().len(), 0);
    }
}
