//! `--clip` and `--crop`: the clipping options shared by subcommands that
//! draw a volume.

use anyhow::{Result, bail};
use clap::Args;
use glam::DVec3;
use penumbra::geometry::{ClipPlane, Clipping, CropBox, CropSpace, MAX_CLIP_PLANES};

#[derive(Args, Clone, Default)]
pub struct ClipArgs {
    /// A clip plane "px,py,pz,nx,ny,nz": a point and a normal in patient mm
    /// (LPS); keeps the side the normal points to. Repeatable, up to 8; given,
    /// they replace a preset's planes.
    #[arg(long, value_parser = parse_clip_plane, allow_hyphen_values = true, value_name = "PLANE")]
    pub clip: Vec<ClipPlane>,
    /// Crop box in voxel indices, inclusive: x0:x1,y0:y1,z0:z1.
    #[arg(long, value_parser = parse_crop, value_name = "BOX")]
    pub crop: Option<CropBox>,
}

impl ClipArgs {
    /// `base` (a preset's clipping, say) with these options applied, checked
    /// against a volume of `dims` voxels.
    pub fn apply(&self, base: Clipping, dims: [usize; 3]) -> Result<Clipping> {
        if self.clip.len() > MAX_CLIP_PLANES {
            bail!("--clip: {} planes given; at most {MAX_CLIP_PLANES}", self.clip.len());
        }
        let mut clipping = base;
        if !self.clip.is_empty() {
            clipping.planes = Default::default();
            for &plane in &self.clip {
                clipping.push(plane);
            }
        }
        if let Some(crop) = self.crop {
            for (axis, name) in ["x", "y", "z"].into_iter().enumerate() {
                let last = dims[axis] as f64 - 1.0;
                if crop.min[axis] > last {
                    bail!("--crop: {name} starts at {} but the volume's {name} indices are 0..={last}", crop.min[axis]);
                }
            }
            clipping.crop = Some(crop);
        }
        Ok(clipping)
    }
}

pub fn parse_clip_plane(s: &str) -> Result<ClipPlane, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("'{s}': give px,py,pz,nx,ny,nz (numbers)"))?;
    match v.as_slice() {
        [px, py, pz, nx, ny, nz] if v.iter().all(|x| x.is_finite()) => {
            let normal = DVec3::new(*nx, *ny, *nz);
            if normal.length() < 1e-9 {
                return Err(format!("'{s}': the normal is zero"));
            }
            Ok(ClipPlane::new(DVec3::new(*px, *py, *pz), normal))
        }
        _ => Err(format!("'{s}': give px,py,pz,nx,ny,nz (six finite numbers)")),
    }
}

pub fn parse_crop(s: &str) -> Result<CropBox, String> {
    let usage = || format!("'{s}': give x0:x1,y0:y1,z0:z1 (voxel indices, x0 ≤ x1)");
    let ranges: Vec<(u64, u64)> = s
        .split(',')
        .map(|r| {
            let (a, b) = r.split_once(':')?;
            let (a, b) = (a.trim().parse::<u64>().ok()?, b.trim().parse::<u64>().ok()?);
            (a <= b).then_some((a, b))
        })
        .collect::<Option<_>>()
        .ok_or_else(usage)?;
    match ranges.as_slice() {
        [x, y, z] => Ok(CropBox {
            min: DVec3::new(x.0 as f64, y.0 as f64, z.0 as f64),
            max: DVec3::new(x.1 as f64, y.1 as f64, z.1 as f64),
            space: CropSpace::Index,
        }),
        _ => Err(usage()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planes_parse_and_reject() {
        let p = parse_clip_plane("1, -2.5, 3, 0, 0, -1").unwrap();
        assert_eq!((p.point_mm, p.normal), (DVec3::new(1.0, -2.5, 3.0), -DVec3::Z));
        assert!(parse_clip_plane("1,2,3,0,0,0").unwrap_err().contains("zero"));
        assert!(parse_clip_plane("1,2,3").is_err());
        assert!(parse_clip_plane("1,2,3,a,0,1").is_err());
        assert!(parse_clip_plane("1,2,3,inf,0,1").is_err());
    }

    #[test]
    fn crops_parse_and_check_the_volume() {
        let c = parse_crop("0:63,10:20,5:5").unwrap();
        assert_eq!((c.min, c.max), (DVec3::new(0.0, 10.0, 5.0), DVec3::new(63.0, 20.0, 5.0)));
        assert!(parse_crop("5:1,0:1,0:1").is_err());
        assert!(parse_crop("0:1,0:1").is_err());
        assert!(parse_crop("-1:1,0:1,0:1").is_err());
        let args = ClipArgs { crop: Some(parse_crop("0:10,0:10,70:80").unwrap()), ..Default::default() };
        let err = args.apply(Clipping::default(), [64, 64, 64]).unwrap_err().to_string();
        assert!(err.contains("z starts at 70") && err.contains("0..=63"), "{err}");
    }

    #[test]
    fn given_planes_replace_the_presets() {
        let mut preset = Clipping::default();
        preset.push(ClipPlane::new(DVec3::ZERO, DVec3::X));
        let args = ClipArgs { clip: vec![parse_clip_plane("0,0,0,0,1,0").unwrap()], crop: None };
        let c = args.apply(preset, [8, 8, 8]).unwrap();
        assert_eq!(c.planes[0].unwrap().normal, DVec3::Y);
        assert!(c.planes[1].is_none());
        assert_eq!(ClipArgs::default().apply(preset, [8, 8, 8]).unwrap(), preset);
    }
}
