//! The packing view: grains as disks, walls, force chains, in one mesh per
//! frame (culled to the visible rectangle, chains below a threshold
//! skipped), with pan, zoom, fit-to-window and a scale bar in d0.

use std::sync::Arc;

use eframe::egui::{self, Color32, Mesh, Pos2, Rect, Sense, Shape, Stroke, Vec2, pos2, vec2};

use crate::stream::Frame;
use crate::stream::palette;

/// How grains are coloured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColorMode {
    /// Small and large grains.
    SizeClass,
    /// Angular velocity ω (blue negative, red positive).
    Rotation,
    /// Contacts per grain.
    Coordination,
    /// Rattlers grey, the load-bearing network coloured.
    Rattlers,
}

impl ColorMode {
    /// All modes with their labels.
    pub const ALL: [(Self, &'static str); 4] = [
        (Self::SizeClass, "size class"),
        (Self::Rotation, "rotation rate ω"),
        (Self::Coordination, "contacts per grain"),
        (Self::Rattlers, "rattlers"),
    ];

    /// Whether it needs per-grain network data in the frames.
    pub fn needs_network(self) -> bool {
        matches!(self, Self::Coordination | Self::Rattlers)
    }
}

/// Layers and view transform.
#[derive(Clone, Debug)]
pub struct ViewState {
    /// Draw grains.
    pub grains: bool,
    /// Draw force chains.
    pub chains: bool,
    /// Draw the walls.
    pub walls: bool,
    /// Draw a radius per grain showing its rotation angle.
    pub orientation: bool,
    /// Grain colours.
    pub color_mode: ColorMode,
    /// Chains with |f_n| below this multiple of the mean are skipped.
    pub chain_threshold: f32,
    /// Chain width in pixels at the mean force.
    pub chain_width: f32,
    /// Zoom relative to fit-to-window.
    pub zoom: f32,
    /// Pan in world units.
    pub pan: Vec2,
    /// Paint the view's background (off when the window's clear colour,
    /// the same colour, shows through).
    pub fill_background: bool,
    /// Shapes drawn in the last paint (grains + chains), for the stats.
    pub drawn: (usize, usize),
    /// Last frame's mesh: once egui has let go of it its buffers are
    /// refilled, so a frame allocates nothing (large fresh allocations
    /// cost page faults every frame).
    mesh: Arc<Mesh>,
}

impl Default for ViewState {
    fn default() -> Self {
        Self {
            grains: true,
            chains: true,
            walls: true,
            orientation: false,
            color_mode: ColorMode::SizeClass,
            chain_threshold: 0.5,
            chain_width: 3.0,
            zoom: 1.0,
            pan: Vec2::ZERO,
            fill_background: true,
            drawn: (0, 0),
            mesh: Arc::new(Mesh::default()),
        }
    }
}

// The colours of `stream::palette`, as the recordings use them. The
// background is the panels' colour, so the window's clear colour can stand
// in for it (a software rasteriser then fills the view's pixels once less).
const fn rgb([r, g, b]: palette::Rgb) -> Color32 {
    Color32::from_rgb(r, g, b)
}
const SMALL: Color32 = rgb(palette::SMALL_GRAIN);
const LARGE: Color32 = rgb(palette::LARGE_GRAIN);
const WALL: Color32 = rgb(palette::WALL_DISK);
const CHAIN: Color32 = rgb(palette::CHAIN);
const SLIDING: Color32 = rgb(palette::SLIDING);
const RATTLER: Color32 = rgb(palette::RATTLER);

fn diverging(x: f32) -> Color32 {
    // x in [-1, 1]: blue, white, red.
    let x = x.clamp(-1.0, 1.0);
    let t = x.abs();
    let (r, g, b) = if x < 0.0 {
        (1.0 - 0.8 * t, 1.0 - 0.6 * t, 1.0)
    } else {
        (1.0, 1.0 - 0.7 * t, 1.0 - 0.8 * t)
    };
    Color32::from_rgb((r * 255.0) as u8, (g * 255.0) as u8, (b * 255.0) as u8)
}

fn coordination_color(z: u16) -> Color32 {
    const P: [Color32; 7] = [
        Color32::from_rgb(220, 220, 220),
        Color32::from_rgb(253, 231, 37),
        Color32::from_rgb(122, 209, 81),
        Color32::from_rgb(34, 168, 132),
        Color32::from_rgb(42, 120, 142),
        Color32::from_rgb(65, 68, 135),
        Color32::from_rgb(68, 1, 84),
    ];
    P[usize::from(z).min(6)]
}

/// Adds a disk as a triangle fan of `segments` around `c`.
fn disk(mesh: &mut Mesh, c: Pos2, r: f32, segments: u32, color: Color32, unit: &[Vec2]) {
    let base = mesh.vertices.len() as u32;
    mesh.colored_vertex(c, color);
    for u in unit {
        mesh.colored_vertex(c + *u * r, color);
    }
    for k in 0..segments {
        mesh.add_triangle(base, base + 1 + k, base + 1 + (k + 1) % segments);
    }
}

fn segment(mesh: &mut Mesh, a: Pos2, b: Pos2, width: f32, color: Color32) {
    let d = b - a;
    let len = d.length();
    if len <= 0.0 {
        return;
    }
    let n = vec2(-d.y, d.x) / len * (0.5 * width);
    let base = mesh.vertices.len() as u32;
    mesh.colored_vertex(a + n, color);
    mesh.colored_vertex(a - n, color);
    mesh.colored_vertex(b - n, color);
    mesh.colored_vertex(b + n, color);
    mesh.add_triangle(base, base + 1, base + 2);
    mesh.add_triangle(base, base + 2, base + 3);
}

/// The world rectangle a frame spans: [0, L_x] × the walls (± a disk).
fn world_rect(frame: &Frame) -> Rect {
    let (y0, y1) = if frame.wall_y[0].is_finite() {
        let pad = frame.wall_disk_diameter.max(1.0);
        (frame.wall_y[0] - pad, frame.wall_y[1] + pad)
    } else {
        let (lo, hi) = frame
            .positions
            .iter()
            .fold((f32::MAX, f32::MIN), |(lo, hi), p| {
                (lo.min(p[1]), hi.max(p[1]))
            });
        (f64::from(lo) - 1.0, f64::from(hi) + 1.0)
    };
    Rect::from_min_max(pos2(0.0, y0 as f32), pos2(frame.lx as f32, y1 as f32))
}

/// Draws the packing into the available space; handles pan and zoom.
pub fn show(ui: &mut egui::Ui, frame: &Frame, state: &mut ViewState) -> egui::Response {
    // Never more than the space left: a minimum size here would paint the
    // packing over the side panel of a small window.
    let size = ui.available_size().max(Vec2::ZERO);
    let (response, painter) = ui.allocate_painter(size, Sense::click_and_drag());
    let rect = response.rect;
    if rect.width() < 20.0 || rect.height() < 20.0 {
        state.drawn = (0, 0);
        return response;
    }
    if state.fill_background {
        painter.rect_filled(rect, 0.0, ui.visuals().panel_fill);
    }
    if frame.positions.is_empty() {
        painter.text(
            rect.center(),
            egui::Align2::CENTER_CENTER,
            "waiting for the packing…",
            egui::FontId::proportional(16.0),
            Color32::GRAY,
        );
        return response;
    }
    let screen = navigate(ui, &response, state, frame);

    if Arc::get_mut(&mut state.mesh).is_none() {
        state.mesh = Arc::new(Mesh::default());
    }
    let mesh = Arc::get_mut(&mut state.mesh).expect("unique after the check");
    mesh.clear();
    let n = frame.positions.len();
    let mean_r_px = frame.radii.iter().sum::<f32>() / n.max(1) as f32 * screen.scale;
    let disk_shape = DiskShape::new((mean_r_px * 0.9).clamp(6.0, 40.0) as u32);
    let drawn_grains = if state.grains {
        draw_grains(mesh, frame, state.color_mode, &screen, &disk_shape)
    } else {
        0
    };
    if state.walls && frame.wall_y[0].is_finite() {
        draw_walls(mesh, frame, &screen, &disk_shape);
    }
    if state.orientation && state.grains {
        draw_orientations(mesh, frame, &screen, (0.08 * mean_r_px).clamp(0.5, 3.0));
    }
    let drawn_chains = if state.chains && !frame.chains.is_empty() {
        draw_chains(
            mesh,
            frame,
            (state.chain_threshold, state.chain_width),
            &screen,
        )
    } else {
        0
    };
    state.drawn = (drawn_grains, drawn_chains);
    // Keep the periodic box's two copies from spilling over the side bars.
    let box_painter = painter.with_clip_rect(Rect::from_x_y_ranges(
        screen.box_left.max(rect.left())..=screen.box_right.min(rect.right()),
        rect.y_range(),
    ));
    box_painter.add(Shape::mesh(state.mesh.clone()));
    scale_bar(&painter, rect, screen.scale);
    response
}

/// Where the box sits on screen: world coordinates to pixels, y up.
struct Screen {
    /// The painted area, also the clip rectangle.
    rect: Rect,
    /// The world point at the rectangle's centre.
    centre: Pos2,
    /// Pixels per unit length (d0).
    scale: f32,
    /// The box's x edges and width in pixels.
    box_left: f32,
    box_right: f32,
    lx_px: f32,
}

impl Screen {
    fn at(&self, x: f32, y: f32) -> Pos2 {
        pos2(
            self.rect.center().x + (x - self.centre.x) * self.scale,
            self.rect.center().y - (y - self.centre.y) * self.scale,
        )
    }
}

/// Applies the user's zoom (wheel, pinch), pan (drag) and reset (double
/// click) to `state` and returns the resulting mapping to the screen.
fn navigate(
    ui: &egui::Ui,
    response: &egui::Response,
    state: &mut ViewState,
    frame: &Frame,
) -> Screen {
    let rect = response.rect;
    let world = world_rect(frame);
    // Fit: scale so the whole box shows, then the user's zoom and pan.
    let fit = (rect.width() / world.width()).min(rect.height() / world.height());
    if response.double_clicked() {
        state.zoom = 1.0;
        state.pan = Vec2::ZERO;
    }
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y + 100.0 * (i.zoom_delta() - 1.0));
        if scroll != 0.0 {
            state.zoom = (state.zoom * (scroll * 0.002).exp()).clamp(0.2, 200.0);
        }
    }
    let scale = fit * state.zoom;
    if response.dragged() {
        state.pan -= response.drag_delta() / scale * vec2(1.0, -1.0);
    }
    let mut screen = Screen {
        rect,
        centre: world.center() + state.pan,
        scale,
        box_left: 0.0,
        box_right: 0.0,
        lx_px: 0.0,
    };
    screen.box_left = screen.at(0.0, 0.0).x;
    screen.box_right = screen.at(frame.lx as f32, 0.0).x;
    screen.lx_px = screen.box_right - screen.box_left;
    screen
}

/// A disk as a polygon: its segment count and unit vertices.
struct DiskShape {
    segments: u32,
    unit: Vec<Vec2>,
}

impl DiskShape {
    fn new(segments: u32) -> Self {
        let unit = (0..segments)
            .map(|k| {
                let a = std::f32::consts::TAU * k as f32 / segments as f32;
                vec2(a.cos(), a.sin())
            })
            .collect();
        Self { segments, unit }
    }
}

/// The grains, coloured by the chosen mode, with the periodic image of
/// those straddling the x boundary; returns how many disks were drawn.
fn draw_grains(
    mesh: &mut Mesh,
    frame: &Frame,
    color_mode: ColorMode,
    screen: &Screen,
    shape: &DiskShape,
) -> usize {
    let n = frame.positions.len();
    let segments = shape.segments as usize;
    mesh.reserve_vertices(n * (segments + 1));
    mesh.reserve_triangles(n * segments);
    let r_max = frame.radii.iter().copied().fold(0.0, f32::max);
    let omega_scale = {
        let rms = (frame.omegas.iter().map(|w| w * w).sum::<f32>() / n.max(1) as f32).sqrt();
        if rms > 0.0 { 1.0 / (3.0 * rms) } else { 1.0 }
    };
    let clip = screen.rect;
    let mut drawn = 0;
    for i in 0..n {
        let p = frame.positions[i];
        let r = frame.radii[i];
        let color = match color_mode {
            ColorMode::SizeClass => {
                if r >= 0.85 * r_max {
                    LARGE
                } else {
                    SMALL
                }
            }
            ColorMode::Rotation => diverging(frame.omegas[i] * omega_scale),
            ColorMode::Coordination => frame
                .contacts
                .get(i)
                .map_or(SMALL, |&z| coordination_color(z)),
            ColorMode::Rattlers => {
                if frame.rattler.get(i).copied().unwrap_or(false) {
                    RATTLER
                } else {
                    LARGE
                }
            }
        };
        let c = screen.at(p[0], p[1]);
        let rp = r * screen.scale;
        // The periodic image that straddles the x boundary shows on both sides.
        for shift in [0.0, screen.lx_px, -screen.lx_px] {
            let cs = pos2(c.x + shift, c.y);
            if shift != 0.0 && !(cs.x + rp > screen.box_left && cs.x - rp < screen.box_right) {
                continue;
            }
            if cs.x + rp < clip.left()
                || cs.x - rp > clip.right()
                || cs.y + rp < clip.top()
                || cs.y - rp > clip.bottom()
            {
                continue;
            }
            disk(mesh, cs, rp, shape.segments, color, &shape.unit);
            drawn += 1;
        }
    }
    drawn
}

/// The wall disks, each at its base site shifted by its wall's offset,
/// wrapped into the box.
fn draw_walls(mesh: &mut Mesh, frame: &Frame, screen: &Screen, shape: &DiskShape) {
    let nw = frame.wall_base_x.len() / 2;
    let r = 0.5 * frame.wall_disk_diameter as f32;
    for (k, &bx) in frame.wall_base_x.iter().enumerate() {
        let side = usize::from(k >= nw);
        let lx = frame.lx as f32;
        let mut x = bx + frame.wall_x[side] as f32;
        x -= lx * (x / lx).floor();
        let c = screen.at(x, frame.wall_y[side] as f32);
        if screen.rect.expand(r * screen.scale).contains(c) {
            disk(mesh, c, r * screen.scale, shape.segments, WALL, &shape.unit);
        }
    }
}

/// A radius per grain along its body angle, so rotation shows.
fn draw_orientations(mesh: &mut Mesh, frame: &Frame, screen: &Screen, width: f32) {
    for i in 0..frame.positions.len() {
        let p = frame.positions[i];
        let c = screen.at(p[0], p[1]);
        if !screen.rect.contains(c) {
            continue;
        }
        let a = frame.angles[i];
        let e = c + vec2(a.cos(), -a.sin()) * frame.radii[i] * screen.scale;
        segment(mesh, c, e, width, Color32::from_gray(225));
    }
}

/// The force chains above the threshold, width by normal force, sliding
/// contacts in their own colour, the periodic copy of a contact that
/// crosses the x boundary; `threshold` in units of the mean normal force,
/// `width` in pixels at the mean. Returns how many segments were drawn.
fn draw_chains(
    mesh: &mut Mesh,
    frame: &Frame,
    (threshold, chain_width): (f32, f32),
    screen: &Screen,
) -> usize {
    let mean = frame.mean_normal_force.max(f32::MIN_POSITIVE);
    let threshold = threshold * mean;
    let mut drawn = 0;
    for c in &frame.chains {
        if c.normal_force < threshold {
            continue;
        }
        let width = (chain_width * c.normal_force / mean).clamp(0.5, 6.0 * chain_width);
        let color = if c.sliding { SLIDING } else { CHAIN };
        let a = screen.at(c.from[0], c.from[1]);
        let b = screen.at(c.to[0], c.to[1]);
        let crosses = b.x < screen.box_left || b.x > screen.box_right;
        let back = if b.x < screen.box_left {
            screen.lx_px
        } else {
            -screen.lx_px
        };
        for shift in [0.0, back] {
            if shift != 0.0 && !crosses {
                break;
            }
            let (a, b) = (pos2(a.x + shift, a.y), pos2(b.x + shift, b.y));
            if !screen.rect.intersects(Rect::from_two_pos(a, b)) {
                continue;
            }
            segment(mesh, a, b, width, color);
            drawn += 1;
        }
    }
    drawn
}

fn scale_bar(painter: &egui::Painter, rect: Rect, scale: f32) {
    // The largest of 1, 2, 5 × 10^k d0 that fits in 150 px.
    let target = 150.0 / scale;
    let p = 10f32.powf(target.log10().floor());
    let len = [5.0, 2.0, 1.0]
        .iter()
        .map(|m| m * p)
        .find(|&l| l <= target)
        .unwrap_or(p);
    let y = rect.bottom() - 14.0;
    let x0 = rect.left() + 14.0;
    let x1 = x0 + len * scale;
    let label = painter.layout_no_wrap(
        format!("{len} d0"),
        egui::FontId::proportional(13.0),
        Color32::from_gray(240),
    );
    let (mid, half_label) = (0.5 * (x0 + x1), 0.5 * label.size().x);
    // A dark plate under bar and label: zoomed in, light grains and yellow
    // chains lie behind them.
    let plate = Rect::from_min_max(
        pos2(x0.min(mid - half_label) - 6.0, y - 8.0 - label.size().y),
        pos2(x1.max(mid + half_label) + 6.0, y + 6.0),
    );
    painter.rect_filled(plate, 3.0, Color32::from_black_alpha(170));
    painter.line_segment(
        [pos2(x0, y), pos2(x1, y)],
        Stroke::new(3.0, Color32::from_gray(240)),
    );
    let label_pos = pos2(mid - half_label, y - 4.0 - label.size().y);
    painter.galley(label_pos, label, Color32::from_gray(240));
}
