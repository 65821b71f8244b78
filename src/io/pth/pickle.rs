//! A pickle machine for the files `torch.save` writes (protocols 2–4): the opcodes, the values
//! they build, and torch's tensor reconstruction calls. Anything else a pickle may call (an
//! optimizer's or a config's classes) becomes an opaque [`Value::Object`], so a checkpoint's
//! non-tensor entries never stop the read.
//!
//! Memo entries are copies taken when the object is memoized; `torch.save` output only refers
//! back to finished objects (storage classes, keys, shared tensors), so this is enough for it.

/// The element types `torch.save` writes as plain storages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DType {
    F64,
    F32,
    F16,
    BF16,
    I64,
    I32,
    I16,
    I8,
    U8,
    Bool,
}

impl DType {
    /// The storage class name (`torch.FloatStorage`, …) → element type; the class for an error.
    fn from_storage(module: &str, class: &str) -> Result<DType, String> {
        let dtype = match (module, class) {
            ("torch", "DoubleStorage") => DType::F64,
            ("torch", "FloatStorage") => DType::F32,
            ("torch", "HalfStorage") => DType::F16,
            ("torch", "BFloat16Storage") => DType::BF16,
            ("torch", "LongStorage") => DType::I64,
            ("torch", "IntStorage") => DType::I32,
            ("torch", "ShortStorage") => DType::I16,
            ("torch", "CharStorage") => DType::I8,
            ("torch", "ByteStorage") => DType::U8,
            ("torch", "BoolStorage") => DType::Bool,
            _ => return Err(format!("{module}.{class}")),
        };
        Ok(dtype)
    }

    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::F64 | DType::I64 => 8,
            DType::F32 | DType::I32 => 4,
            DType::F16 | DType::BF16 | DType::I16 => 2,
            DType::I8 | DType::U8 | DType::Bool => 1,
        }
    }

    /// One little-endian element (`b.len() == self.size()`) as f32.
    pub fn to_f32(self, b: &[u8]) -> f32 {
        let a = |n: usize| -> [u8; 8] {
            let mut out = [0u8; 8];
            out[..n].copy_from_slice(&b[..n]);
            out
        };
        match self {
            DType::F64 => f64::from_le_bytes(a(8)) as f32,
            DType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            DType::F16 => half::f16::from_le_bytes([b[0], b[1]]).to_f32(),
            DType::BF16 => half::bf16::from_le_bytes([b[0], b[1]]).to_f32(),
            DType::I64 => i64::from_le_bytes(a(8)) as f32,
            DType::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
            DType::I16 => i16::from_le_bytes([b[0], b[1]]) as f32,
            DType::I8 => b[0] as i8 as f32,
            DType::U8 | DType::Bool => b[0] as f32,
        }
    }
}

/// A storage named by a persistent id: its zip entry key and element type (or the unsupported
/// storage class).
#[derive(Debug, Clone, PartialEq)]
pub struct StorageRef {
    pub key: String,
    pub dtype: Result<DType, String>,
}

/// A tensor view of a storage (`_rebuild_tensor_v2`): element offset, shape and strides.
#[derive(Debug, Clone, PartialEq)]
pub struct TensorRef {
    pub storage: StorageRef,
    pub offset: usize,
    pub shape: Vec<usize>,
    pub stride: Vec<usize>,
}

/// What the machine builds.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    List(Vec<Value>),
    Tuple(Vec<Value>),
    /// Entries in insertion order (plain dicts and `OrderedDict`s alike).
    Dict(Vec<(Value, Value)>),
    /// A class or function named by GLOBAL / STACK_GLOBAL.
    Global {
        module: String,
        name: String,
    },
    Storage(StorageRef),
    Tensor(Box<TensorRef>),
    /// An instance or call result this reader does not interpret (its class name).
    Object(String),
}

impl Value {
    /// A short name of the kind of value, for errors.
    pub fn type_name(&self) -> String {
        match self {
            Value::None => "None".into(),
            Value::Bool(_) => "bool".into(),
            Value::Int(_) => "int".into(),
            Value::Float(_) => "float".into(),
            Value::Str(_) => "str".into(),
            Value::Bytes(_) => "bytes".into(),
            Value::List(_) => "list".into(),
            Value::Tuple(_) => "tuple".into(),
            Value::Dict(_) => "dict".into(),
            Value::Global { module, name } => format!("{module}.{name}"),
            Value::Storage(_) => "storage".into(),
            Value::Tensor(_) => "tensor".into(),
            Value::Object(class) => format!("{class} object"),
        }
    }

    /// A dict key as a path segment (strings and integers; other keys are not named).
    pub fn as_key(&self) -> Option<String> {
        match self {
            Value::Str(s) => Some(s.clone()),
            Value::Int(i) => Some(i.to_string()),
            _ => None,
        }
    }
}

/// One entry of the machine's stack: a value or a MARK.
enum Slot {
    Mark,
    Value(Value),
}

struct Machine<'a> {
    bytes: &'a [u8],
    pos: usize,
    stack: Vec<Slot>,
    memo: std::collections::HashMap<u64, Value>,
}

type R<T> = Result<T, String>;

/// Runs the pickle in `bytes` and returns the object it builds.
pub fn load(bytes: &[u8]) -> R<Value> {
    let mut m = Machine {
        bytes,
        pos: 0,
        stack: Vec::new(),
        memo: Default::default(),
    };
    m.run()
}

impl Machine<'_> {
    fn take(&mut self, n: usize) -> R<&[u8]> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or_else(|| {
                format!(
                    "a complete pickle; it ends inside an opcode at byte {}",
                    self.pos
                )
            })?;
        let out = &self.bytes[self.pos..end];
        self.pos = end;
        Ok(out)
    }

    fn u8(&mut self) -> R<u8> {
        Ok(self.take(1)?[0])
    }

    fn u16(&mut self) -> R<u16> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }

    fn u32(&mut self) -> R<u32> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self) -> R<u64> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes(b.try_into().map_err(|_| "8 bytes")?))
    }

    fn line(&mut self) -> R<String> {
        let rest = &self.bytes[self.pos..];
        let n = rest
            .iter()
            .position(|&c| c == b'\n')
            .ok_or("a newline-terminated argument")?;
        let s = String::from_utf8_lossy(&rest[..n]).into_owned();
        self.pos += n + 1;
        Ok(s)
    }

    fn text(&mut self, n: usize) -> R<Value> {
        let b = self.take(n)?;
        Ok(Value::Str(
            std::str::from_utf8(b)
                .map_err(|_| "UTF-8 text in a string opcode")?
                .to_string(),
        ))
    }

    fn push(&mut self, v: Value) {
        self.stack.push(Slot::Value(v));
    }

    fn pop(&mut self) -> R<Value> {
        match self.stack.pop() {
            Some(Slot::Value(v)) => Ok(v),
            Some(Slot::Mark) => Err("a value on the stack, found a MARK".into()),
            None => Err("a value on the stack, found it empty".into()),
        }
    }

    fn top(&mut self) -> R<&mut Value> {
        match self.stack.last_mut() {
            Some(Slot::Value(v)) => Ok(v),
            _ => Err("a value on top of the stack".into()),
        }
    }

    /// The values above the topmost MARK, which is removed.
    fn pop_mark(&mut self) -> R<Vec<Value>> {
        let at = self
            .stack
            .iter()
            .rposition(|s| matches!(s, Slot::Mark))
            .ok_or("a MARK on the stack")?;
        let items = self.stack.split_off(at + 1);
        self.stack.pop();
        Ok(items
            .into_iter()
            .map(|s| match s {
                Slot::Value(v) => v,
                Slot::Mark => unreachable!("the topmost MARK was found above"),
            })
            .collect())
    }

    fn memo_get(&self, key: u64) -> R<Value> {
        self.memo
            .get(&key)
            .cloned()
            .ok_or_else(|| format!("memo entry {key} to exist"))
    }

    fn memo_put(&mut self, key: u64) -> R<()> {
        let v = match self.stack.last() {
            Some(Slot::Value(v)) => v.clone(),
            _ => return Err("a value to memoize".into()),
        };
        self.memo.insert(key, v);
        Ok(())
    }

    fn run(&mut self) -> R<Value> {
        loop {
            let at = self.pos;
            let op = self.u8()?;
            self.step(op)
                .map_err(|e| format!("{e} (opcode 0x{op:02x} at byte {at})"))?;
            if op == b'.' {
                return self.pop();
            }
        }
    }

    fn step(&mut self, op: u8) -> R<()> {
        match op {
            0x80 => {
                let proto = self.u8()?;
                if proto > 5 {
                    return Err(format!("pickle protocol <= 5, found {proto}"));
                }
            }
            0x95 => {
                self.u64()?; // FRAME: a length hint only
            }
            b'.' => {}
            b'(' => self.stack.push(Slot::Mark),
            b'0' => {
                self.pop()?;
            }
            b'1' => {
                self.pop_mark()?;
            }
            b'2' => {
                let v = self.top()?.clone();
                self.push(v);
            }
            b'N' => self.push(Value::None),
            0x88 => self.push(Value::Bool(true)),
            0x89 => self.push(Value::Bool(false)),
            b'J' => {
                let v = self.u32()? as i32;
                self.push(Value::Int(v as i64));
            }
            b'K' => {
                let v = self.u8()?;
                self.push(Value::Int(v as i64));
            }
            b'M' => {
                let v = self.u16()?;
                self.push(Value::Int(v as i64));
            }
            0x8a | 0x8b => {
                let n = if op == 0x8a {
                    self.u8()? as usize
                } else {
                    self.u32()? as usize
                };
                let b = self.take(n)?;
                if n > 8 {
                    return Err(format!("an integer of at most 8 bytes, found {n}"));
                }
                let mut v: i64 = 0;
                for (i, &byte) in b.iter().enumerate() {
                    v |= (byte as i64) << (8 * i);
                }
                if n > 0 && n < 8 && b[n - 1] & 0x80 != 0 {
                    v -= 1i64 << (8 * n);
                }
                self.push(Value::Int(v));
            }
            b'I' | b'L' => {
                let s = self.line()?;
                let s = s.trim_end_matches('L');
                let v = match s {
                    "00" => Value::Bool(false),
                    "01" => Value::Bool(true),
                    _ => Value::Int(s.parse().map_err(|_| format!("an integer, found {s:?}"))?),
                };
                self.push(v);
            }
            b'G' => {
                let b = self.take(8)?;
                let v = f64::from_be_bytes(b.try_into().map_err(|_| "8 bytes")?);
                self.push(Value::Float(v));
            }
            b'F' => {
                let s = self.line()?;
                let v = s
                    .trim()
                    .parse()
                    .map_err(|_| format!("a float, found {s:?}"))?;
                self.push(Value::Float(v));
            }
            b'X' => {
                let n = self.u32()? as usize;
                let v = self.text(n)?;
                self.push(v);
            }
            0x8c => {
                let n = self.u8()? as usize;
                let v = self.text(n)?;
                self.push(v);
            }
            0x8d => {
                let n = self.u64()? as usize;
                let v = self.text(n)?;
                self.push(v);
            }
            b'T' | b'B' => {
                let n = self.u32()? as usize;
                let b = self.take(n)?.to_vec();
                self.push(Value::Bytes(b));
            }
            b'U' | b'C' => {
                let n = self.u8()? as usize;
                let b = self.take(n)?.to_vec();
                self.push(Value::Bytes(b));
            }
            0x8e => {
                let n = self.u64()? as usize;
                let b = self.take(n)?.to_vec();
                self.push(Value::Bytes(b));
            }
            b'}' => self.push(Value::Dict(Vec::new())),
            b']' => self.push(Value::List(Vec::new())),
            b')' => self.push(Value::Tuple(Vec::new())),
            0x8f => self.push(Value::List(Vec::new())), // EMPTY_SET, read as a list
            b'd' => {
                let items = self.pop_mark()?;
                let dict = pairs(items)?;
                self.push(Value::Dict(dict));
            }
            b'l' => {
                let items = self.pop_mark()?;
                self.push(Value::List(items));
            }
            b't' => {
                let items = self.pop_mark()?;
                self.push(Value::Tuple(items));
            }
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                if self.stack.len() < n {
                    return Err(format!("{n} values for a tuple"));
                }
                let mut items = Vec::with_capacity(n);
                for _ in 0..n {
                    items.push(self.pop()?);
                }
                items.reverse();
                self.push(Value::Tuple(items));
            }
            0x91 => {
                let items = self.pop_mark()?; // FROZENSET, read as a list
                self.push(Value::List(items));
            }
            b's' => {
                let v = self.pop()?;
                let k = self.pop()?;
                dict_mut(self.top()?)?.push((k, v));
            }
            b'u' => {
                let items = pairs(self.pop_mark()?)?;
                dict_mut(self.top()?)?.extend(items);
            }
            b'a' => {
                let v = self.pop()?;
                list_mut(self.top()?)?.push(v);
            }
            b'e' | 0x90 => {
                let items = self.pop_mark()?;
                list_mut(self.top()?)?.extend(items);
            }
            b'q' => {
                let k = self.u8()? as u64;
                self.memo_put(k)?;
            }
            b'r' => {
                let k = self.u32()? as u64;
                self.memo_put(k)?;
            }
            b'p' => {
                let s = self.line()?;
                let k = s
                    .parse()
                    .map_err(|_| format!("a memo index, found {s:?}"))?;
                self.memo_put(k)?;
            }
            0x94 => {
                let k = self.memo.len() as u64;
                self.memo_put(k)?;
            }
            b'h' => {
                let k = self.u8()? as u64;
                let v = self.memo_get(k)?;
                self.push(v);
            }
            b'j' => {
                let k = self.u32()? as u64;
                let v = self.memo_get(k)?;
                self.push(v);
            }
            b'g' => {
                let s = self.line()?;
                let k = s
                    .parse()
                    .map_err(|_| format!("a memo index, found {s:?}"))?;
                let v = self.memo_get(k)?;
                self.push(v);
            }
            b'c' => {
                let module = self.line()?;
                let name = self.line()?;
                self.push(Value::Global { module, name });
            }
            0x93 => {
                let name = self.pop()?;
                let module = self.pop()?;
                match (module, name) {
                    (Value::Str(module), Value::Str(name)) => {
                        self.push(Value::Global { module, name })
                    }
                    _ => return Err("STACK_GLOBAL with string module and name".into()),
                }
            }
            b'Q' => {
                let pid = self.pop()?;
                let v = persistent_load(pid)?;
                self.push(v);
            }
            b'P' => {
                return Err("binary persistent ids (PERSID is never written by torch.save)".into());
            }
            b'R' => {
                let args = self.pop()?;
                let callable = self.pop()?;
                let v = reduce(callable, args)?;
                self.push(v);
            }
            0x81 => {
                let _args = self.pop()?;
                let class = self.pop()?;
                self.push(Value::Object(class.type_name()));
            }
            0x92 => {
                let _kwargs = self.pop()?;
                let _args = self.pop()?;
                let class = self.pop()?;
                self.push(Value::Object(class.type_name()));
            }
            b'b' => {
                // BUILD: set state on the object below. Dicts (OrderedDict's `_metadata`) and
                // opaque objects keep what they are; torch's tensors carry no state here.
                let _state = self.pop()?;
                self.top()?;
            }
            other => return Err(format!("an opcode torch.save writes, found 0x{other:02x}")),
        }
        Ok(())
    }
}

fn pairs(items: Vec<Value>) -> R<Vec<(Value, Value)>> {
    if !items.len().is_multiple_of(2) {
        return Err("key/value pairs for a dict".into());
    }
    let mut it = items.into_iter();
    let mut out = Vec::new();
    while let (Some(k), Some(v)) = (it.next(), it.next()) {
        out.push((k, v));
    }
    Ok(out)
}

fn dict_mut(v: &mut Value) -> R<&mut Vec<(Value, Value)>> {
    match v {
        Value::Dict(d) => Ok(d),
        other => Err(format!(
            "a dict to set items on, found {}",
            other.type_name()
        )),
    }
}

fn list_mut(v: &mut Value) -> R<&mut Vec<Value>> {
    match v {
        Value::List(l) => Ok(l),
        other => Err(format!("a list to append to, found {}", other.type_name())),
    }
}

fn int(v: &Value, what: &str) -> R<usize> {
    match v {
        Value::Int(i) if *i >= 0 => Ok(*i as usize),
        other => Err(format!(
            "a non-negative integer {what}, found {}",
            other.type_name()
        )),
    }
}

fn ints(v: &Value, what: &str) -> R<Vec<usize>> {
    match v {
        Value::Tuple(items) | Value::List(items) => items.iter().map(|i| int(i, what)).collect(),
        other => Err(format!("a tuple {what}, found {}", other.type_name())),
    }
}

/// `('storage', storage_class, key, location, numel)` → the storage it names.
fn persistent_load(pid: Value) -> R<Value> {
    let Value::Tuple(items) = pid else {
        return Err(format!("a persistent id tuple, found {}", pid.type_name()));
    };
    match items.as_slice() {
        [Value::Str(kind), class, Value::Str(key), _location, _numel] if kind == "storage" => {
            let dtype = match class {
                Value::Global { module, name } => DType::from_storage(module, name),
                other => Err(other.type_name()),
            };
            Ok(Value::Storage(StorageRef {
                key: key.clone(),
                dtype,
            }))
        }
        _ => Err("a persistent id ('storage', class, key, location, numel)".into()),
    }
}

/// A call `callable(*args)`: torch's tensor and parameter rebuilds and `OrderedDict()` are
/// interpreted, anything else is an opaque object.
fn reduce(callable: Value, args: Value) -> R<Value> {
    let Value::Global { module, name } = &callable else {
        return Ok(Value::Object(callable.type_name()));
    };
    let fields = match &args {
        Value::Tuple(fields) => fields.as_slice(),
        _ => &[],
    };
    match (module.as_str(), name.as_str()) {
        ("collections", "OrderedDict") => Ok(Value::Dict(Vec::new())),
        ("torch._utils", "_rebuild_tensor_v2") | ("torch._utils", "_rebuild_tensor") => {
            let [Value::Storage(storage), offset, shape, stride, ..] = fields else {
                return Err(format!("{module}.{name}(storage, offset, size, stride, …)"));
            };
            let shape = ints(shape, "size")?;
            let stride = ints(stride, "stride")?;
            if shape.len() != stride.len() {
                return Err(format!(
                    "as many strides as dimensions, found size {shape:?} and stride {stride:?}"
                ));
            }
            Ok(Value::Tensor(Box::new(TensorRef {
                storage: storage.clone(),
                offset: int(offset, "storage offset")?,
                shape,
                stride,
            })))
        }
        ("torch._utils", "_rebuild_parameter")
        | ("torch._utils", "_rebuild_parameter_with_state") => match fields.first() {
            Some(t @ Value::Tensor(_)) => Ok(t.clone()),
            _ => Err(format!("{module}.{name}(tensor, …)")),
        },
        ("torch._utils", other) if other.starts_with("_rebuild_") => Err(format!(
            "a dense tensor; {module}.{other} (quantized, sparse or other tensor kinds) is not supported"
        )),
        _ => Ok(Value::Object(format!("{module}.{name}"))),
    }
}
