//! Iterators over cells: all cells, a region, a circle, a polygon, a line, and sliding
//! windows. Every iterator yields each of its cells exactly once and never a cell
//! outside the map.

mod circle;
mod line;
mod polygon;
mod region;
mod window;

pub use circle::CircleIter;
pub use line::LineIter;
pub use polygon::{polygon_area, PolygonIter};
pub use region::RegionIter;
pub use window::{EdgePolicy, SlidingWindows, Window, WindowSpec};
