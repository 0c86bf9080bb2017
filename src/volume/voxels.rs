//! Typed voxel storage: voxels stay in the type they were stored in on disk
//! (a 512³ int16 CT stays 256 MiB), and are read as `f64` only through
//! [`Voxel::to_f64`] where a computation needs it.

use std::fmt;
use std::str::FromStr;

/// The element type of a volume's stored values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VoxelType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
}

impl VoxelType {
    pub const ALL: [VoxelType; 7] =
        [VoxelType::U8, VoxelType::I8, VoxelType::U16, VoxelType::I16, VoxelType::U32, VoxelType::I32, VoxelType::F32];

    pub fn size_bytes(self) -> usize {
        match self {
            VoxelType::U8 | VoxelType::I8 => 1,
            VoxelType::U16 | VoxelType::I16 => 2,
            VoxelType::U32 | VoxelType::I32 | VoxelType::F32 => 4,
        }
    }

    /// Short name used on the command line and in `info` output (`i16`, `f32`).
    pub fn name(self) -> &'static str {
        match self {
            VoxelType::U8 => "u8",
            VoxelType::I8 => "i8",
            VoxelType::U16 => "u16",
            VoxelType::I16 => "i16",
            VoxelType::U32 => "u32",
            VoxelType::I32 => "i32",
            VoxelType::F32 => "f32",
        }
    }

    /// The full range of values the type can hold, as `f64`.
    pub fn limits(self) -> (f64, f64) {
        match self {
            VoxelType::U8 => (0.0, u8::MAX as f64),
            VoxelType::I8 => (i8::MIN as f64, i8::MAX as f64),
            VoxelType::U16 => (0.0, u16::MAX as f64),
            VoxelType::I16 => (i16::MIN as f64, i16::MAX as f64),
            VoxelType::U32 => (0.0, u32::MAX as f64),
            VoxelType::I32 => (i32::MIN as f64, i32::MAX as f64),
            VoxelType::F32 => (f32::MIN as f64, f32::MAX as f64),
        }
    }
}

impl fmt::Display for VoxelType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for VoxelType {
    type Err = String;

    /// Accepts penumbra's short names and the usual C / NRRD / NumPy spellings.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = match s.to_ascii_lowercase().as_str() {
            "u8" | "uint8" | "uchar" | "unsigned char" | "uint8_t" => VoxelType::U8,
            "i8" | "int8" | "char" | "signed char" | "int8_t" => VoxelType::I8,
            "u16" | "uint16" | "ushort" | "unsigned short" | "uint16_t" => VoxelType::U16,
            "i16" | "int16" | "short" | "signed short" | "int16_t" => VoxelType::I16,
            "u32" | "uint32" | "uint" | "unsigned int" | "uint32_t" => VoxelType::U32,
            "i32" | "int32" | "int" | "signed int" | "int32_t" => VoxelType::I32,
            "f32" | "float" | "float32" => VoxelType::F32,
            _ => {
                return Err(format!("unknown voxel type '{s}' (expected one of u8, i8, u16, i16, u32, i32, f32)"));
            }
        };
        Ok(t)
    }
}

/// A scalar type that can be stored in a [`VoxelData`].
pub trait Voxel: bytemuck::Pod + Send + Sync + PartialOrd + 'static {
    const TYPE: VoxelType;
    fn to_f64(self) -> f64;
    /// The nearest f32 (exact for every type but large 32-bit integers).
    fn to_f32(self) -> f32;
    /// Rounds toward zero and saturates at the type's limits (Rust `as` semantics).
    fn from_f64(v: f64) -> Self;
    /// Reverse the byte order (for big-endian files on little-endian hosts).
    fn swap_bytes(self) -> Self;
    fn wrap(data: Vec<Self>) -> VoxelData;
}

macro_rules! impl_voxel {
    ($t:ty, $variant:ident, |$v:ident| $swap:expr) => {
        impl Voxel for $t {
            const TYPE: VoxelType = VoxelType::$variant;
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline]
            fn swap_bytes(self) -> Self {
                let $v = self;
                $swap
            }
            fn wrap(data: Vec<Self>) -> VoxelData {
                VoxelData::$variant(data)
            }
        }
    };
}

impl_voxel!(u8, U8, |v| v);
impl_voxel!(i8, I8, |v| v);
impl_voxel!(u16, U16, |v| v.swap_bytes());
impl_voxel!(i16, I16, |v| v.swap_bytes());
impl_voxel!(u32, U32, |v| v.swap_bytes());
impl_voxel!(i32, I32, |v| v.swap_bytes());
impl_voxel!(f32, F32, |v| f32::from_bits(v.to_bits().swap_bytes()));

/// Voxel values in x-fastest order (index = x + X·(y + Y·z)), in their stored type.
#[derive(Clone, Debug, PartialEq)]
pub enum VoxelData {
    U8(Vec<u8>),
    I8(Vec<i8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    U32(Vec<u32>),
    I32(Vec<i32>),
    F32(Vec<f32>),
}

/// Runs `$body` with `$s` bound to the typed slice inside a [`VoxelData`].
#[macro_export]
macro_rules! with_voxels {
    ($data:expr, |$s:ident| $body:expr) => {
        match $data {
            $crate::volume::VoxelData::U8($s) => $body,
            $crate::volume::VoxelData::I8($s) => $body,
            $crate::volume::VoxelData::U16($s) => $body,
            $crate::volume::VoxelData::I16($s) => $body,
            $crate::volume::VoxelData::U32($s) => $body,
            $crate::volume::VoxelData::I32($s) => $body,
            $crate::volume::VoxelData::F32($s) => $body,
        }
    };
}

impl VoxelData {
    /// A zero-filled buffer of `len` voxels. The allocation is lazily backed
    /// by the OS, so pages are only touched when they are written.
    pub fn zeroed(voxel_type: VoxelType, len: usize) -> VoxelData {
        match voxel_type {
            VoxelType::U8 => VoxelData::U8(vec![0; len]),
            VoxelType::I8 => VoxelData::I8(vec![0; len]),
            VoxelType::U16 => VoxelData::U16(vec![0; len]),
            VoxelType::I16 => VoxelData::I16(vec![0; len]),
            VoxelType::U32 => VoxelData::U32(vec![0; len]),
            VoxelType::I32 => VoxelData::I32(vec![0; len]),
            VoxelType::F32 => VoxelData::F32(vec![0.0; len]),
        }
    }

    pub fn voxel_type(&self) -> VoxelType {
        match self {
            VoxelData::U8(_) => VoxelType::U8,
            VoxelData::I8(_) => VoxelType::I8,
            VoxelData::U16(_) => VoxelType::U16,
            VoxelData::I16(_) => VoxelType::I16,
            VoxelData::U32(_) => VoxelType::U32,
            VoxelData::I32(_) => VoxelType::I32,
            VoxelData::F32(_) => VoxelType::F32,
        }
    }

    pub fn len(&self) -> usize {
        with_voxels!(self, |s| s.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The stored value at a linear index, as `f64`.
    pub fn get_f64(&self, index: usize) -> f64 {
        with_voxels!(self, |s| s[index].to_f64())
    }

    /// The raw bytes in native byte order.
    pub fn as_bytes(&self) -> &[u8] {
        with_voxels!(self, |s| bytemuck::cast_slice(s))
    }

    /// The raw bytes in native byte order, for filling a buffer from a reader.
    pub fn as_bytes_mut(&mut self) -> &mut [u8] {
        with_voxels!(self, |s| bytemuck::cast_slice_mut(s))
    }

    /// Reverses the byte order of every voxel in place.
    pub fn swap_bytes(&mut self) {
        use rayon::prelude::*;
        with_voxels!(self, |s| s.par_iter_mut().for_each(|v| *v = v.swap_bytes()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_common_type_spellings() {
        assert_eq!("short".parse::<VoxelType>(), Ok(VoxelType::I16));
        assert_eq!("uint8_t".parse::<VoxelType>(), Ok(VoxelType::U8));
        assert_eq!("F32".parse::<VoxelType>(), Ok(VoxelType::F32));
        assert!("complex".parse::<VoxelType>().is_err());
        for t in VoxelType::ALL {
            assert_eq!(t.name().parse::<VoxelType>(), Ok(t));
        }
    }

    #[test]
    fn swapping_bytes_twice_is_identity() {
        let mut d = VoxelData::F32(vec![1.5, -2.25, f32::MAX]);
        let orig = d.clone();
        d.swap_bytes();
        assert_ne!(d, orig);
        d.swap_bytes();
        assert_eq!(d, orig);
        let mut d = VoxelData::I16(vec![0x0102]);
        d.swap_bytes();
        assert_eq!(d, VoxelData::I16(vec![0x0201]));
    }

    #[test]
    fn zeroed_has_requested_type_and_size() {
        for t in VoxelType::ALL {
            let d = VoxelData::zeroed(t, 10);
            assert_eq!(d.voxel_type(), t);
            assert_eq!(d.as_bytes().len(), 10 * t.size_bytes());
        }
    }
}
