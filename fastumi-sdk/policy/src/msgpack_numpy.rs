//! numpy arrays in msgpack, the way openpi-client's `msgpack_numpy` writes and reads them.
//!
//! An array is a msgpack map whose four keys are msgpack **bin** (Python `bytes`):
//! `__ndarray__` -> true, `data` -> the raw C-order bytes (bin), `dtype` -> the numpy dtype
//! string (`<f4`, `<f8`, `|u1`, ...; sent as str, accepted as str or bin), `shape` -> an
//! array of ints. A map with *str* keys of the same names is a plain dict to the Python
//! side, so the keys must be bin. A numpy scalar is `__npgeneric__` -> true, `data` -> the
//! value. Everything here is checked: a reply that does not decode is an error that says
//! why, never a panic.

use rmpv::Value;

/// Element types this client sends and accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DType {
    /// `|u1`
    U8,
    /// `<f4`
    F32,
    /// `<f8`
    F64,
    /// `<i4`
    I32,
    /// `<i8`
    I64,
}

impl DType {
    /// The numpy dtype string.
    pub fn numpy(self) -> &'static str {
        match self {
            DType::U8 => "|u1",
            DType::F32 => "<f4",
            DType::F64 => "<f8",
            DType::I32 => "<i4",
            DType::I64 => "<i8",
        }
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::U8 => 1,
            DType::F32 | DType::I32 => 4,
            DType::F64 | DType::I64 => 8,
        }
    }

    /// Parses a numpy dtype string; `=` and `<` are little-endian on every machine this
    /// runs on, `|` for single bytes. Big-endian and other types are refused by name.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "|u1" | "u1" | "<u1" | "=u1" | "uint8" => Some(DType::U8),
            "<f4" | "=f4" | "f4" | "float32" => Some(DType::F32),
            "<f8" | "=f8" | "f8" | "float64" => Some(DType::F64),
            "<i4" | "=i4" | "i4" | "int32" => Some(DType::I32),
            "<i8" | "=i8" | "i8" | "int64" => Some(DType::I64),
            _ => None,
        }
    }
}

/// A decoded (or to-be-encoded) numpy array.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    /// Element type.
    pub dtype: DType,
    /// Shape (C order).
    pub shape: Vec<usize>,
    /// Raw little-endian bytes.
    pub data: Vec<u8>,
}

impl NdArray {
    /// An array of `f32` values.
    pub fn from_f32(shape: Vec<usize>, values: &[f32]) -> Self {
        NdArray {
            dtype: DType::F32,
            shape,
            data: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    /// An array of bytes (images).
    pub fn from_u8(shape: Vec<usize>, values: Vec<u8>) -> Self {
        NdArray {
            dtype: DType::U8,
            shape,
            data: values,
        }
    }

    /// Number of elements the shape holds.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// True when the shape holds no element.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values as `f64`, whatever the numeric type.
    pub fn to_f64(&self) -> Vec<f64> {
        let d = &self.data;
        match self.dtype {
            DType::U8 => d.iter().map(|&b| b as f64).collect(),
            DType::F32 => d
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64)
                .collect(),
            DType::I32 => d
                .chunks_exact(4)
                .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f64)
                .collect(),
            DType::F64 => d
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
                .collect(),
            DType::I64 => d
                .chunks_exact(8)
                .map(|c| {
                    i64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f64
                })
                .collect(),
        }
    }

    /// The msgpack map openpi's `msgpack_numpy.unpackb` turns back into this array.
    pub fn to_value(&self) -> Value {
        let key = |k: &str| Value::Binary(k.as_bytes().to_vec());
        Value::Map(vec![
            (key("__ndarray__"), Value::Boolean(true)),
            (key("data"), Value::Binary(self.data.clone())),
            (key("dtype"), Value::String(self.dtype.numpy().into())),
            (
                key("shape"),
                Value::Array(self.shape.iter().map(|&s| Value::from(s as u64)).collect()),
            ),
        ])
    }

    /// Decodes an array map; `Ok(None)` when `v` is not one (a plain value or dict).
    pub fn from_value(v: &Value) -> std::result::Result<Option<Self>, String> {
        let Value::Map(entries) = v else {
            return Ok(None);
        };
        let get = |name: &str| {
            entries.iter().find_map(|(k, val)| match k {
                Value::Binary(b) if b == name.as_bytes() => Some(val),
                _ => None,
            })
        };
        if get("__ndarray__").is_none() {
            if entries
                .iter()
                .any(|(k, _)| k.as_str() == Some("__ndarray__"))
            {
                return Err(
                    "an array map with str keys (numpy arrays need msgpack bin keys)".into(),
                );
            }
            return Ok(None);
        }
        let dtype_s = match get("dtype") {
            Some(Value::String(s)) => s.as_str().map(str::to_string),
            Some(Value::Binary(b)) => String::from_utf8(b.clone()).ok(),
            _ => None,
        }
        .ok_or("array without a dtype string")?;
        let dtype = DType::parse(&dtype_s)
            .ok_or_else(|| format!("unsupported dtype {dtype_s:?} (want u1, i4, i8, f4 or f8)"))?;
        let shape = match get("shape") {
            Some(Value::Array(dims)) => dims
                .iter()
                .map(|d| d.as_u64().map(|u| u as usize))
                .collect::<Option<Vec<_>>>()
                .ok_or("shape holds a value that is not a non-negative int")?,
            _ => return Err("array without a shape list".into()),
        };
        let data = match get("data") {
            Some(Value::Binary(b)) => b.clone(),
            _ => return Err("array without bin data".into()),
        };
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or("shape overflows")?;
        if count.checked_mul(dtype.size()) != Some(data.len()) {
            return Err(format!(
                "{} data bytes for shape {shape:?} of {dtype_s}",
                data.len()
            ));
        }
        Ok(Some(NdArray { dtype, shape, data }))
    }
}

/// The value under a str key of a msgpack map (`None` when absent or `map` is no map).
pub fn map_get<'a>(map: &'a Value, key: &str) -> Option<&'a Value> {
    match map {
        Value::Map(entries) => entries.iter().find_map(|(k, v)| match k {
            Value::String(s) if s.as_str() == Some(key) => Some(v),
            Value::Binary(b) if b == key.as_bytes() => Some(v),
            _ => None,
        }),
        _ => None,
    }
}

/// Encodes a value to msgpack bytes.
pub fn pack(v: &Value) -> Vec<u8> {
    let mut out = Vec::new();
    // Writing into a Vec cannot fail.
    let _ = rmpv::encode::write_value(&mut out, v);
    out
}

/// Decodes msgpack bytes; trailing bytes are an error.
pub fn unpack(bytes: &[u8]) -> std::result::Result<Value, String> {
    let mut rd = bytes;
    let v = rmpv::decode::read_value(&mut rd).map_err(|e| format!("not msgpack: {e}"))?;
    if !rd.is_empty() {
        return Err(format!("{} bytes after the msgpack value", rd.len()));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_round_trip_with_bin_keys() {
        let a = NdArray::from_f32(vec![2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, -6.5]);
        let v = a.to_value();
        let Value::Map(entries) = &v else {
            panic!("not a map")
        };
        assert!(entries.iter().all(|(k, _)| matches!(k, Value::Binary(_))));
        let back = NdArray::from_value(&unpack(&pack(&v)).unwrap())
            .unwrap()
            .unwrap();
        assert_eq!(back, a);
        assert_eq!(back.to_f64(), vec![1.0, 2.0, 3.0, 4.0, 5.0, -6.5]);
    }

    #[test]
    fn malformed_arrays_are_named_and_plain_maps_pass() {
        let plain = Value::Map(vec![(Value::from("a"), Value::from(1))]);
        assert_eq!(NdArray::from_value(&plain).unwrap(), None);
        let str_keys = Value::Map(vec![(Value::from("__ndarray__"), Value::Boolean(true))]);
        assert!(
            NdArray::from_value(&str_keys)
                .unwrap_err()
                .contains("bin keys")
        );
        let mut a = NdArray::from_f32(vec![4], &[1.0; 4]).to_value();
        if let Value::Map(e) = &mut a {
            e[1].1 = Value::Binary(vec![0; 7]);
        }
        assert!(
            NdArray::from_value(&a)
                .unwrap_err()
                .contains("7 data bytes")
        );
        let mut b = NdArray::from_f32(vec![1], &[1.0]).to_value();
        if let Value::Map(e) = &mut b {
            e[2].1 = Value::from(">f4");
        }
        assert!(NdArray::from_value(&b).unwrap_err().contains(">f4"));
        assert!(unpack(&[0x92, 0x01]).unwrap_err().contains("not msgpack"));
        assert!(unpack(&[0x01, 0x02]).unwrap_err().contains("after"));
    }
}
