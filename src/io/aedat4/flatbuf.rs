//! Just enough FlatBuffers for AEDAT4, written by hand: bounds-checked reading of tables,
//! vectors and strings, and a front-to-back builder for the few fixed layouts the writer emits.
//!
//! A buffer starts with a `u32` offset to its root table, then a 4-byte file identifier. A table
//! starts with an `i32` whose subtraction from the table's position gives its vtable: `u16` vtable
//! size, `u16` table size, then one `u16` offset per field (0: absent, the schema default). A
//! vector or string field holds a `u32` offset, relative to the field, to a `u32` length followed
//! by the elements. Every read here checks its bounds and returns an error instead of panicking.

/// A malformed buffer: the reason.
pub(crate) type FbError = &'static str;

/// A flatbuffer (without its size prefix).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Fb<'a> {
    pub(crate) buf: &'a [u8],
}

impl<'a> Fb<'a> {
    fn bytes<const N: usize>(&self, pos: usize) -> Result<[u8; N], FbError> {
        pos.checked_add(N)
            .and_then(|end| self.buf.get(pos..end))
            .map(|b| b.try_into().expect("N bytes"))
            .ok_or("offset outside the buffer")
    }

    pub(crate) fn u16(&self, pos: usize) -> Result<u16, FbError> {
        self.bytes(pos).map(u16::from_le_bytes)
    }

    pub(crate) fn u32(&self, pos: usize) -> Result<u32, FbError> {
        self.bytes(pos).map(u32::from_le_bytes)
    }

    /// The root table, after checking the file identifier.
    pub(crate) fn root(&self, identifier: &[u8; 4]) -> Result<Table<'a>, FbError> {
        if self.buf.get(4..8) != Some(&identifier[..]) {
            return Err("wrong file identifier");
        }
        Table::at(*self, self.u32(0)? as usize)
    }
}

/// A table inside a flatbuffer.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Table<'a> {
    fb: Fb<'a>,
    pos: usize,
    vtable: usize,
    vtable_len: usize,
    table_len: usize,
}

impl<'a> Table<'a> {
    pub(crate) fn at(fb: Fb<'a>, pos: usize) -> Result<Self, FbError> {
        let soffset = i32::from_le_bytes(fb.bytes(pos)?);
        let vtable = i64::try_from(pos).map_err(|_| "offset")? - i64::from(soffset);
        let vtable = usize::try_from(vtable).map_err(|_| "vtable outside the buffer")?;
        let vtable_len = usize::from(fb.u16(vtable)?);
        let table_len = usize::from(fb.u16(vtable + 2)?);
        if vtable_len < 4 || vtable_len % 2 != 0 || vtable + vtable_len > fb.buf.len() {
            return Err("bad vtable size");
        }
        if table_len < 4 || pos + table_len > fb.buf.len() {
            return Err("bad table size");
        }
        Ok(Table {
            fb,
            pos,
            vtable,
            vtable_len,
            table_len,
        })
    }

    /// Position of field `index`, or `None` if absent.
    fn field(&self, index: usize) -> Result<Option<usize>, FbError> {
        let entry = 4 + 2 * index;
        if entry + 2 > self.vtable_len {
            return Ok(None);
        }
        let off = usize::from(self.fb.u16(self.vtable + entry)?);
        if off == 0 {
            return Ok(None);
        }
        if off >= self.table_len {
            return Err("field outside its table");
        }
        Ok(Some(self.pos + off))
    }

    fn scalar<const N: usize>(&self, index: usize) -> Result<Option<[u8; N]>, FbError> {
        match self.field(index)? {
            Some(p) => self.fb.bytes(p).map(Some),
            None => Ok(None),
        }
    }

    pub(crate) fn i64(&self, index: usize, default: i64) -> Result<i64, FbError> {
        Ok(self.scalar(index)?.map_or(default, i64::from_le_bytes))
    }

    pub(crate) fn i32(&self, index: usize, default: i32) -> Result<i32, FbError> {
        Ok(self.scalar(index)?.map_or(default, i32::from_le_bytes))
    }

    pub(crate) fn i16(&self, index: usize, default: i16) -> Result<i16, FbError> {
        Ok(self.scalar(index)?.map_or(default, i16::from_le_bytes))
    }

    pub(crate) fn i8(&self, index: usize, default: i8) -> Result<i8, FbError> {
        Ok(self.scalar::<1>(index)?.map_or(default, |b| b[0] as i8))
    }

    pub(crate) fn f32(&self, index: usize, default: f32) -> Result<f32, FbError> {
        Ok(self.scalar(index)?.map_or(default, f32::from_le_bytes))
    }

    /// Field `index` as a vector of `elem`-byte elements: (position of the first, count).
    pub(crate) fn vector(
        &self,
        index: usize,
        elem: usize,
    ) -> Result<Option<(usize, usize)>, FbError> {
        let Some(p) = self.field(index)? else {
            return Ok(None);
        };
        let start = p
            .checked_add(self.fb.u32(p)? as usize)
            .ok_or("vector offset")?;
        let len = self.fb.u32(start)? as usize;
        let first = start + 4;
        let bytes = len.checked_mul(elem).ok_or("vector length")?;
        if first
            .checked_add(bytes)
            .is_none_or(|end| end > self.fb.buf.len())
        {
            return Err("vector outside the buffer");
        }
        Ok(Some((first, len)))
    }

    /// Element `i` of a vector of tables starting at `first`.
    pub(crate) fn table_at(&self, first: usize, i: usize) -> Result<Table<'a>, FbError> {
        let p = first + 4 * i;
        let target = p
            .checked_add(self.fb.u32(p)? as usize)
            .ok_or("table offset")?;
        Table::at(self.fb, target)
    }

    /// Field `index` as a string (bytes, without the terminating NUL).
    pub(crate) fn string(&self, index: usize) -> Result<Option<&'a [u8]>, FbError> {
        Ok(self
            .vector(index, 1)?
            .map(|(first, len)| &self.fb.buf[first..first + len]))
    }
}

/// Builds one size-prefixed flatbuffer front to back: size prefix, root offset, identifier, then
/// whatever the caller lays out (vtables before their tables, vectors after the fields pointing
/// at them), with alignment counted from the start of the buffer.
#[derive(Debug)]
pub(crate) struct Builder {
    pub(crate) buf: Vec<u8>,
}

impl Builder {
    /// A buffer whose root table will be at the next `table_align`-aligned position after the
    /// vtable the caller writes first.
    pub(crate) fn new(identifier: &[u8; 4], capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(capacity + 64);
        buf.extend_from_slice(&[0; 8]);
        buf.extend_from_slice(identifier);
        Builder { buf }
    }

    pub(crate) fn pos(&self) -> usize {
        self.buf.len()
    }

    pub(crate) fn align(&mut self, to: usize) {
        while self.buf.len() % to != 0 {
            self.buf.push(0);
        }
    }

    /// Pads so that the position plus `ahead` is aligned to `to`.
    pub(crate) fn align_ahead(&mut self, ahead: usize, to: usize) {
        while (self.buf.len() + ahead) % to != 0 {
            self.buf.push(0);
        }
    }

    pub(crate) fn u16s(&mut self, values: &[u16]) -> usize {
        self.align(2);
        let at = self.pos();
        for v in values {
            self.buf.extend_from_slice(&v.to_le_bytes());
        }
        at
    }

    pub(crate) fn put(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// Writes `value` at `at` (a placeholder written earlier).
    pub(crate) fn patch_u32(&mut self, at: usize, value: u32) {
        self.buf[at..at + 4].copy_from_slice(&value.to_le_bytes());
    }

    /// Starts a table at the current (aligned) position, pointing at `vtable`.
    pub(crate) fn table_start(&mut self, vtable: usize) -> usize {
        let at = self.pos();
        self.put(&((at - vtable) as i32).to_le_bytes());
        at
    }

    /// Makes the table at `table` the root, pads the end to 8 bytes and fills the size prefix.
    pub(crate) fn finish(mut self, root: usize) -> Vec<u8> {
        self.align(8);
        let size = (self.buf.len() - 4) as u32;
        self.patch_u32(0, size);
        self.patch_u32(4, (root - 4) as u32);
        self.buf
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_what_the_builder_lays_out_and_rejects_bad_offsets() {
        let mut b = Builder::new(b"TEST", 0);
        let vt = b.u16s(&[8, 12, 4, 0]); // field 0 at +4, field 1 absent
        b.align(4);
        let t = b.table_start(vt);
        let field = b.pos();
        b.put(&[0; 4]);
        b.put(&[0; 4]);
        let vec = b.pos();
        b.patch_u32(field, (vec - field) as u32);
        b.put(&3u32.to_le_bytes());
        b.put(b"abc\0");
        let buf = b.finish(t);
        let fb = Fb { buf: &buf[4..] };
        let root = fb.root(b"TEST").unwrap();
        assert_eq!(root.string(0).unwrap(), Some(&b"abc"[..]));
        assert_eq!(root.i64(1, -1).unwrap(), -1);
        assert_eq!(root.i32(7, 5).unwrap(), 5);
        assert!(fb.root(b"XXXX").is_err());
        for cut in 0..buf.len() - 4 {
            let fb = Fb {
                buf: &buf[4..4 + cut],
            };
            let _ = fb.root(b"TEST").and_then(|r| r.string(0));
        }
        let mut bad = buf.clone();
        bad[4] = 0xff;
        assert!(Fb { buf: &bad[4..] }.root(b"TEST").is_err());
    }
}
