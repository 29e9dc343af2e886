//! The ground surface: relief + materials + water, and its ground-truth class map.

use trav_gridmap::{GridGeometry, GridMap, Size};

use crate::shapes::P2;
use crate::terrain::{value_noise, Terrain};
use crate::world::{WorldError, WorldSpec};

/// What is at a point of the ground.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Surface {
    /// Height of the surface (ground, or water where it is deeper than the ground).
    pub height: f64,
    /// Index into `WorldSpec::materials` of the ground material (under water too).
    pub material: usize,
    /// Ground-truth class id (`WorldSpec::classes` order).
    pub class: u16,
    /// Index into `WorldSpec::water` when the point is under water.
    pub water: Option<usize>,
}

/// A world's ground, ready to query anywhere.
#[derive(Clone, Debug)]
pub struct Ground {
    spec: WorldSpec,
    terrain: Terrain,
    material_class: Vec<u16>,
    region_material: Vec<usize>,
    water_class: Vec<u16>,
}

impl Ground {
    pub fn new(spec: &WorldSpec) -> Result<Self, WorldError> {
        let terrain = Terrain::new(&spec.terrain, spec.seed, &spec.name)?;
        let id = |name: &str| spec.class_id(name).unwrap_or(0);
        Ok(Ground {
            terrain,
            material_class: spec.materials.iter().map(|m| id(&m.class)).collect(),
            region_material: spec
                .regions
                .iter()
                .map(|r| {
                    spec.materials
                        .iter()
                        .position(|m| m.name == r.material)
                        .unwrap_or(0)
                })
                .collect(),
            water_class: spec.water.iter().map(|w| id(&w.class)).collect(),
            spec: spec.clone(),
        })
    }

    pub fn spec(&self) -> &WorldSpec {
        &self.spec
    }

    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }

    /// The material painted at a point: the last region that contains it (regions
    /// paint over earlier ones); the first region's material where none does.
    pub fn material_at(&self, p: P2) -> usize {
        self.spec
            .regions
            .iter()
            .zip(&self.region_material)
            .rev()
            .find(|(r, _)| r.area.contains(p))
            .map_or(self.region_material[0], |(_, &m)| m)
    }

    /// Height of the ground itself: relief + the material's offset and roughness.
    pub fn ground_height(&self, p: P2) -> f64 {
        self.ground_height_on(p, self.material_at(p))
    }

    /// [`Ground::ground_height`] when the material at `p` is already known: the region
    /// search is the costly part of a point query.
    fn ground_height_on(&self, p: P2, material: usize) -> f64 {
        let m = &self.spec.materials[material];
        let mut h = self.terrain.height(p[0], p[1]) + m.height_offset;
        if m.roughness > 0.0 {
            let seed = self.spec.seed ^ 0xA5A5_0000 ^ (material as u64);
            // Value noise has an RMS of about 0.4 of its amplitude.
            h += m.roughness / 0.4 * value_noise(p[0], p[1], m.roughness_scale, seed);
        }
        h
    }

    /// The surface at a point: ground, or water where a water body's level is above
    /// the ground.
    pub fn surface(&self, p: P2) -> Surface {
        let material = self.material_at(p);
        let ground = self.ground_height_on(p, material);
        for (i, w) in self.spec.water.iter().enumerate().rev() {
            if w.level > ground && w.area.contains(p) {
                return Surface {
                    height: w.level,
                    material,
                    class: self.water_class[i],
                    water: Some(i),
                };
            }
        }
        Surface {
            height: ground,
            material,
            class: self.material_class[material],
            water: None,
        }
    }

    /// The ground-truth class map of the ground surface at `resolution` (m), covering
    /// the world's extent: layer `class` (class id as f32, sampled at cell centres) and
    /// layer `elevation`. Obstacles are added by the obstacle model.
    pub fn class_map(&self, resolution: f64) -> Result<GridMap, WorldError> {
        let e = self.spec.extent;
        let bad = |m: String| WorldError::Invalid {
            path: self.spec.name.clone(),
            message: m,
        };
        if resolution.is_nan() || resolution <= 0.0 {
            return Err(bad(format!(
                "class map resolution must be positive, got {resolution}"
            )));
        }
        let nx = ((e.max[0] - e.min[0]) / resolution).ceil() as usize;
        let ny = ((e.max[1] - e.min[1]) / resolution).ceil() as usize;
        if nx.saturating_mul(ny) > 100_000_000 {
            return Err(bad(format!(
                "a {nx}×{ny} class map is too large; use a coarser resolution"
            )));
        }
        let geometry = GridGeometry::new(resolution, Size::new(nx, ny), e.min)
            .map_err(|err| bad(err.to_string()))?;
        let mut map = GridMap::new(geometry, "map");
        let mut classes = vec![0.0f32; nx * ny];
        let mut heights = vec![0.0f32; nx * ny];
        for iy in 0..ny {
            for ix in 0..nx {
                let c = geometry.cell_center(trav_gridmap::Index::new(ix, iy));
                let s = self.surface(c);
                classes[iy * nx + ix] = s.class as f32;
                heights[iy * nx + ix] = s.height as f32;
            }
        }
        map.add_layer("class", 0.0).data().copy_from_slice(&classes);
        map.add_layer("elevation", 0.0)
            .data()
            .copy_from_slice(&heights);
        Ok(map)
    }
}
