//! A small SVG document builder for top-down maps: a world→pixel transform fitted to world
//! bounds (y flipped so that world +y is image up), drawing primitives in world metres, labels
//! with a white halo and a greedy no-overlap test, a title band, a legend and a scale bar.
//!
//! The output is deterministic: every number is written with two decimals, elements appear in
//! the order they were drawn, and nothing depends on time or the machine.

use std::fmt::Write as _;

/// The font every picture names; [`super::svg_to_png`] loads exactly this face from the
/// bundled file so that text renders the same on every machine.
pub const FONT_FAMILY: &str = "DejaVu Sans";

/// Narrowest picture built (px): below this nothing is readable.
pub const MIN_WIDTH_PX: u32 = 200;
/// Widest picture built (px): a bound on memory for the rasteriser.
pub const MAX_WIDTH_PX: u32 = 8000;
/// Tallest map area (px); a tall, thin world gets a smaller scale instead of a huge image.
pub const MAX_MAP_HEIGHT_PX: f64 = 8000.0;

/// An sRGB colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// White.
    pub const WHITE: Rgb = Rgb(255, 255, 255);
    /// Black.
    pub const BLACK: Rgb = Rgb(0, 0, 0);

    /// `#rrggbb`.
    pub fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0, self.1, self.2)
    }
}

impl std::fmt::Display for Rgb {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.hex())
    }
}

/// How the ends of an open line are drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LineCap {
    /// Flat, exactly at the end point (walls end exactly at a door's jamb).
    #[default]
    Butt,
    /// Half a disc past the end point.
    Round,
    /// Half a square past the end point.
    Square,
}

impl LineCap {
    fn as_str(self) -> &'static str {
        match self {
            LineCap::Butt => "butt",
            LineCap::Round => "round",
            LineCap::Square => "square",
        }
    }
}

/// Fill and stroke of a shape. Widths are in pixels, so that a line stays visible at any scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Style {
    /// Fill colour; `None` leaves the inside empty.
    pub fill: Option<Rgb>,
    /// Stroke colour; `None` draws no outline.
    pub stroke: Option<Rgb>,
    /// Stroke width (px).
    pub stroke_width_px: f64,
    /// Opacity of the whole shape, 0 (invisible) to 1 (opaque).
    pub opacity: f64,
    /// Line ends.
    pub cap: LineCap,
    /// Dash pattern `[on, off]` (px); `None` for a solid line.
    pub dash_px: Option<[f64; 2]>,
}

impl Default for Style {
    fn default() -> Self {
        Style {
            fill: None,
            stroke: None,
            stroke_width_px: 1.0,
            opacity: 1.0,
            cap: LineCap::Butt,
            dash_px: None,
        }
    }
}

impl Style {
    /// A filled shape without outline.
    pub fn fill(color: Rgb) -> Self {
        Style {
            fill: Some(color),
            ..Style::default()
        }
    }

    /// A stroked line or outline without fill.
    pub fn stroke(color: Rgb, width_px: f64) -> Self {
        Style {
            stroke: Some(color),
            stroke_width_px: width_px,
            ..Style::default()
        }
    }

    /// This style with an outline.
    pub fn with_stroke(self, color: Rgb, width_px: f64) -> Self {
        Style {
            stroke: Some(color),
            stroke_width_px: width_px,
            ..self
        }
    }

    /// This style at the given opacity (clamped to 0..=1).
    pub fn with_opacity(self, opacity: f64) -> Self {
        Style {
            opacity: opacity.clamp(0.0, 1.0),
            ..self
        }
    }

    /// This style with the given line ends.
    pub fn with_cap(self, cap: LineCap) -> Self {
        Style { cap, ..self }
    }

    /// This style dashed `[on, off]` (px).
    pub fn with_dash(self, on_px: f64, off_px: f64) -> Self {
        Style {
            dash_px: Some([on_px, off_px]),
            ..self
        }
    }

    fn attrs(&self) -> String {
        let mut s = String::new();
        match self.fill {
            Some(c) => {
                let _ = write!(s, r#" fill="{c}""#);
            }
            None => s.push_str(r#" fill="none""#),
        }
        if let Some(c) = self.stroke {
            let _ = write!(
                s,
                r#" stroke="{c}" stroke-width="{}" stroke-linecap="{}" stroke-linejoin="round""#,
                num(self.stroke_width_px),
                self.cap.as_str()
            );
            if let Some([on, off]) = self.dash_px {
                let _ = write!(s, r#" stroke-dasharray="{} {}""#, num(on), num(off));
            }
        }
        if self.opacity < 1.0 {
            let _ = write!(s, r#" opacity="{}""#, num(self.opacity));
        }
        s
    }
}

/// Which point of a text its position names, horizontally.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Anchor {
    /// The left end.
    Start,
    /// The middle.
    #[default]
    Middle,
    /// The right end.
    End,
}

/// How a text is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextStyle {
    /// Font size (px).
    pub size_px: f64,
    /// Text colour.
    pub color: Rgb,
    /// Horizontal anchor of the position.
    pub anchor: Anchor,
    /// Heavier strokes (the regular face outlined in the text colour).
    pub bold: bool,
    /// Draw a white outline under the glyphs so the text reads over anything.
    pub halo: bool,
}

impl TextStyle {
    /// Dark, centred, haloed text of the given size.
    pub fn label(size_px: f64) -> Self {
        TextStyle {
            size_px,
            color: Rgb(34, 34, 34),
            anchor: Anchor::Middle,
            bold: false,
            halo: true,
        }
    }

    /// This style in another colour.
    pub fn with_color(self, color: Rgb) -> Self {
        TextStyle { color, ..self }
    }

    /// This style, bold.
    pub fn bold(self) -> Self {
        TextStyle { bold: true, ..self }
    }

    /// This style with another anchor.
    pub fn with_anchor(self, anchor: Anchor) -> Self {
        TextStyle { anchor, ..self }
    }
}

/// An axis-aligned box in pixels `[min_x, min_y, max_x, max_y]` (image y down).
pub type PxBox = [f64; 4];

fn boxes_overlap(a: &PxBox, b: &PxBox) -> bool {
    a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3]
}

/// The little picture in front of a legend line.
#[derive(Clone, Debug, PartialEq)]
pub enum Swatch {
    /// A filled square (rooms, areas).
    Area {
        /// Fill.
        fill: Rgb,
        /// Outline.
        stroke: Rgb,
    },
    /// A short line of some width (walls, doors, routes).
    Line {
        /// Colour.
        color: Rgb,
        /// Width (px).
        width_px: f64,
    },
    /// A dot (objects, nodes).
    Dot {
        /// Colour.
        color: Rgb,
    },
    /// A ring: a white dot with a thick coloured outline (start and end markers).
    Ring {
        /// Outline colour.
        color: Rgb,
    },
}

/// One line of the legend.
#[derive(Clone, Debug, PartialEq)]
pub struct LegendEntry {
    /// Its picture.
    pub swatch: Swatch,
    /// Its text.
    pub label: String,
}

/// Layout of a picture around its map area.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CanvasLayout {
    /// Width of the whole picture (px), clamped to [`MIN_WIDTH_PX`]..=[`MAX_WIDTH_PX`].
    pub width_px: u32,
    /// Empty border around the map (px).
    pub margin_px: f64,
    /// Height of the title band above the map (px); 0 for none.
    pub header_px: f64,
}

impl Default for CanvasLayout {
    fn default() -> Self {
        CanvasLayout {
            width_px: 1400,
            margin_px: 24.0,
            header_px: 0.0,
        }
    }
}

/// The world→pixel transform of a canvas: uniform scale, y flipped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelFromWorld {
    /// Scale (px per metre).
    pub px_per_m: f64,
    /// World x shown at pixel x = `left_px`.
    pub min_x_m: f64,
    /// World y shown at pixel y = `top_px`.
    pub max_y_m: f64,
    /// Pixel x of `min_x_m`.
    pub left_px: f64,
    /// Pixel y of `max_y_m`.
    pub top_px: f64,
}

impl PixelFromWorld {
    /// The pixel position `[x, y]` (y down) of a world point `[x, y]` (m, y up).
    pub fn point(&self, p_world: [f64; 2]) -> [f64; 2] {
        [
            self.left_px + (p_world[0] - self.min_x_m) * self.px_per_m,
            self.top_px + (self.max_y_m - p_world[1]) * self.px_per_m,
        ]
    }

    /// A world length (m) in pixels.
    pub fn length(&self, length_m: f64) -> f64 {
        length_m * self.px_per_m
    }
}

/// An SVG picture under construction. Shapes are drawn in call order; labels go to a layer
/// above all shapes; the title band, legend and scale bar are added by [`Canvas::finish`].
#[derive(Clone, Debug)]
pub struct Canvas {
    tf: PixelFromWorld,
    width_px: f64,
    margin_px: f64,
    map_bottom_px: f64,
    shapes: String,
    labels: String,
    placed: Vec<PxBox>,
    title: Option<(String, Option<String>)>,
    legend: Vec<LegendEntry>,
    scale_bar: bool,
}

/// Formats a coordinate: two decimals, no `-0.00`, non-finite values as 0 (never invalid SVG).
pub(crate) fn num(x: f64) -> String {
    if !x.is_finite() {
        return "0".into();
    }
    let s = format!("{x:.2}");
    if s == "-0.00" { "0.00".into() } else { s }
}

/// Escapes text for XML character data and attribute values.
pub fn xml_escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for ch in text.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // Control characters are not allowed in XML 1.0; drop them rather than fail.
            c if (c as u32) < 0x20 && c != '\t' && c != '\n' && c != '\r' => {}
            c => out.push(c),
        }
    }
    out
}

/// Estimated advance width (px) of `text` in DejaVu Sans at `size_px`: per-class averages of
/// the face's advance widths, good to ~10 % for label layout (exact metrics are not needed to
/// avoid pile-ups).
pub fn text_width_px(text: &str, size_px: f64, bold: bool) -> f64 {
    let em: f64 = text
        .chars()
        .map(|c| match c {
            ' ' => 0.32,
            'i' | 'j' | 'l' | '.' | ',' | ':' | ';' | '\'' | '|' | '!' => 0.28,
            'f' | 't' | 'r' | '(' | ')' | '-' => 0.40,
            'm' | 'w' => 0.90,
            'M' | 'W' => 0.95,
            c if c.is_ascii_uppercase() => 0.72,
            c if c.is_ascii_digit() => 0.64,
            _ => 0.60,
        })
        .sum();
    em * size_px * if bold { 1.08 } else { 1.0 }
}

/// The pixel box of a text centred vertically on `center_px[1]` with the style's anchor at
/// `center_px[0]`.
pub fn text_box_px(center_px: [f64; 2], text: &str, style: &TextStyle) -> PxBox {
    let w = text_width_px(text, style.size_px, style.bold);
    let h = style.size_px * 1.15;
    let x0 = match style.anchor {
        Anchor::Start => center_px[0],
        Anchor::Middle => center_px[0] - w / 2.0,
        Anchor::End => center_px[0] - w,
    };
    [x0, center_px[1] - h / 2.0, x0 + w, center_px[1] + h / 2.0]
}

fn points_attr(points_px: impl Iterator<Item = [f64; 2]>) -> String {
    let mut s = String::new();
    for (i, p) in points_px.enumerate() {
        if i > 0 {
            s.push(' ');
        }
        let _ = write!(s, "{},{}", num(p[0]), num(p[1]));
    }
    s
}

impl Canvas {
    /// A canvas whose map area shows `world_bounds_m` `[min_x, min_y, max_x, max_y]` (m) at a
    /// fixed scale chosen so that the bounds span the layout's width less two margins (or less,
    /// if the map would be taller than [`MAX_MAP_HEIGHT_PX`]). Empty or non-finite bounds are
    /// replaced by a 1 m square so that a picture is always produced.
    pub fn new(world_bounds_m: [f64; 4], layout: CanvasLayout) -> Canvas {
        let [mut x0, mut y0, mut x1, mut y1] = world_bounds_m;
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite())
            || x1 < x0
            || y1 < y0
        {
            [x0, y0, x1, y1] = [0.0, 0.0, 1.0, 1.0];
        }
        // A degenerate span (a single point or line) still gets a finite scale.
        let span_x = (x1 - x0).max(0.1);
        let span_y = (y1 - y0).max(0.1);
        let width_px = f64::from(layout.width_px.clamp(MIN_WIDTH_PX, MAX_WIDTH_PX));
        let margin_px = layout.margin_px.clamp(0.0, width_px / 4.0);
        let header_px = layout.header_px.clamp(0.0, 400.0);
        let avail_w = width_px - 2.0 * margin_px;
        let px_per_m = (avail_w / span_x).min(MAX_MAP_HEIGHT_PX / span_y);
        let map_w = span_x * px_per_m;
        let top_px = margin_px + header_px;
        let tf = PixelFromWorld {
            px_per_m,
            min_x_m: x0,
            max_y_m: y0 + span_y,
            // Centre the map horizontally when the height limit made it narrower.
            left_px: margin_px + (avail_w - map_w) / 2.0,
            top_px,
        };
        Canvas {
            tf,
            width_px,
            margin_px,
            map_bottom_px: top_px + span_y * px_per_m,
            shapes: String::new(),
            labels: String::new(),
            placed: Vec::new(),
            title: None,
            legend: Vec::new(),
            scale_bar: false,
        }
    }

    /// The world→pixel transform.
    pub fn transform(&self) -> &PixelFromWorld {
        &self.tf
    }

    /// Scale (px per metre).
    pub fn px_per_m(&self) -> f64 {
        self.tf.px_per_m
    }

    /// A filled and/or stroked closed polygon with corners in world metres.
    pub fn polygon(&mut self, points_world: &[[f64; 2]], style: &Style) {
        if points_world.len() < 2 {
            return;
        }
        let pts = points_attr(points_world.iter().map(|p| self.tf.point(*p)));
        let _ = writeln!(self.shapes, r#"<polygon points="{pts}"{}/>"#, style.attrs());
    }

    /// An open line through points in world metres (the fill of `style` is ignored).
    pub fn polyline(&mut self, points_world: &[[f64; 2]], style: &Style) {
        if points_world.len() < 2 {
            return;
        }
        let pts = points_attr(points_world.iter().map(|p| self.tf.point(*p)));
        let style = Style {
            fill: None,
            ..*style
        };
        let _ = writeln!(
            self.shapes,
            r#"<polyline points="{pts}"{}/>"#,
            style.attrs()
        );
    }

    /// A straight line between two world points.
    pub fn line(&mut self, a_world: [f64; 2], b_world: [f64; 2], style: &Style) {
        let (a, b) = (self.tf.point(a_world), self.tf.point(b_world));
        let style = Style {
            fill: None,
            ..*style
        };
        let _ = writeln!(
            self.shapes,
            r#"<line x1="{}" y1="{}" x2="{}" y2="{}"{}/>"#,
            num(a[0]),
            num(a[1]),
            num(b[0]),
            num(b[1]),
            style.attrs()
        );
    }

    /// A circle of a fixed pixel radius at a world point (a marker: same size at any scale).
    pub fn circle(&mut self, center_world: [f64; 2], radius_px: f64, style: &Style) {
        let c = self.tf.point(center_world);
        let _ = writeln!(
            self.shapes,
            r#"<circle cx="{}" cy="{}" r="{}"{}/>"#,
            num(c[0]),
            num(c[1]),
            num(radius_px.max(0.0)),
            style.attrs()
        );
    }

    /// A rectangle of full size `size_m` `[along x, along y]` in its own frame, centred at
    /// `center_world` and turned by `yaw_rad` about world z (an oriented box's footprint).
    pub fn rotated_rect(
        &mut self,
        center_world: [f64; 2],
        size_m: [f64; 2],
        yaw_rad: f64,
        style: &Style,
    ) {
        let (s, c) = yaw_rad.sin_cos();
        let (hx, hy) = (size_m[0] / 2.0, size_m[1] / 2.0);
        let corners = [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]].map(|[u, v]| {
            [
                center_world[0] + c * u - s * v,
                center_world[1] + s * u + c * v,
            ]
        });
        self.polygon(&corners, style);
    }

    /// A circular arc centred on `center_world`, from `from_world` to the direction of
    /// `to_world` the short way round, with radius `|from − center|` (a door's swing).
    pub fn arc(
        &mut self,
        center_world: [f64; 2],
        from_world: [f64; 2],
        to_world: [f64; 2],
        style: &Style,
    ) {
        let c = self.tf.point(center_world);
        let a = self.tf.point(from_world);
        let b = self.tf.point(to_world);
        let r = ((a[0] - c[0]).powi(2) + (a[1] - c[1]).powi(2)).sqrt();
        let lb = ((b[0] - c[0]).powi(2) + (b[1] - c[1]).powi(2)).sqrt();
        if r <= 0.0 || lb <= 0.0 {
            return;
        }
        let b = [c[0] + (b[0] - c[0]) * r / lb, c[1] + (b[1] - c[1]) * r / lb];
        // In SVG's y-down frame, sweep-flag 1 turns in the positive-angle direction, which is
        // the one where cross(a − c, b − c) > 0.
        let cross = (a[0] - c[0]) * (b[1] - c[1]) - (a[1] - c[1]) * (b[0] - c[0]);
        let sweep = u8::from(cross > 0.0);
        let style = Style {
            fill: None,
            ..*style
        };
        let _ = writeln!(
            self.shapes,
            r#"<path d="M{},{} A{},{} 0 0 {sweep} {},{}"{}/>"#,
            num(a[0]),
            num(a[1]),
            num(r),
            num(r),
            num(b[0]),
            num(b[1]),
            style.attrs()
        );
    }

    /// Text at a world point, in the label layer (above every shape), not checked for
    /// overlap but remembered so that later [`Canvas::place_label`] calls avoid it.
    pub fn text(&mut self, pos_world: [f64; 2], text: &str, style: &TextStyle) {
        let p = self.tf.point(pos_world);
        self.placed.push(text_box_px(p, text, style));
        let el = text_element(p, text, style);
        self.labels.push_str(&el);
    }

    /// Marks a pixel box as taken (a marker that labels must not cover).
    pub fn reserve_px(&mut self, area: PxBox) {
        self.placed.push(area);
    }

    /// Whether a pixel box lies inside the picture's map band (full width, from the top to
    /// just under the map) and is clear of every placed label and reserved area.
    pub fn is_free_px(&self, area: &PxBox) -> bool {
        let inside = area[0] >= 2.0
            && area[2] <= self.width_px - 2.0
            && area[1] >= 2.0
            && area[3] <= self.map_bottom_px + self.margin_px * 0.5;
        inside && !self.placed.iter().any(|b| boxes_overlap(b, area))
    }

    /// Places a label at the first of `candidates_px` (pixel position of the text's anchor
    /// point, vertically centred, and the anchor to use there) where it lies inside the picture
    /// and overlaps nothing placed before, and returns that candidate's index. If none is
    /// free, a `required` label goes to the first candidate anyway and an optional one is
    /// skipped (`None`): a simple greedy rule that avoids pile-ups.
    ///
    /// Complexity: O(c · p) for c candidates and p labels placed so far.
    pub fn place_label(
        &mut self,
        candidates_px: &[([f64; 2], Anchor)],
        text: &str,
        style: &TextStyle,
        required: bool,
    ) -> Option<usize> {
        let at = |i: usize| {
            let (pos, anchor) = candidates_px[i];
            (pos, TextStyle { anchor, ..*style })
        };
        let i = (0..candidates_px.len())
            .find(|&i| {
                let (pos, st) = at(i);
                self.is_free_px(&text_box_px(pos, text, &st))
            })
            .or_else(|| (required && !candidates_px.is_empty()).then_some(0))?;
        let (pos, st) = at(i);
        self.placed.push(text_box_px(pos, text, &st));
        self.labels.push_str(&text_element(pos, text, &st));
        Some(i)
    }

    /// Sets the title (and an optional smaller subtitle) shown in the header band.
    pub fn set_title(&mut self, title: impl Into<String>, subtitle: Option<String>) {
        self.title = Some((title.into(), subtitle));
    }

    /// Sets the legend drawn in a box under the map.
    pub fn set_legend(&mut self, entries: Vec<LegendEntry>) {
        self.legend = entries;
    }

    /// Draws a scale bar under the map (1 m when that is at least 40 px long, else the
    /// shortest of 2, 5, 10, 20, 50, 100 m that is).
    pub fn set_scale_bar(&mut self, shown: bool) {
        self.scale_bar = shown;
    }

    /// Length (m) of the scale bar at this canvas's scale.
    pub fn scale_bar_m(&self) -> f64 {
        [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0]
            .into_iter()
            .find(|m| m * self.tf.px_per_m >= 40.0)
            .unwrap_or(100.0)
    }

    /// The finished SVG document.
    pub fn finish(&self) -> String {
        let w = self.width_px;
        let m = self.margin_px;
        let mut footer = String::new();
        let y = self.map_bottom_px + m * 0.75;
        let mut footer_h: f64 = 0.0;
        let mut x = m;
        if self.scale_bar {
            let len_m = self.scale_bar_m();
            let len_px = self.tf.length(len_m);
            let (bx, by) = (x + 4.0, y + 16.0);
            let _ = writeln!(
                footer,
                r##"<rect x="{}" y="{}" width="{}" height="6" fill="#222222"/>"##,
                num(bx),
                num(by),
                num(len_px)
            );
            for tx in [bx, bx + len_px] {
                let _ = writeln!(
                    footer,
                    r##"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="#222222" stroke-width="1.5"/>"##,
                    num(tx),
                    num(by - 4.0),
                    num(tx),
                    num(by + 10.0)
                );
            }
            let label = if len_m == 1.0 {
                "1 m".to_string()
            } else {
                format!("{len_m:.0} m")
            };
            let style = TextStyle::label(13.0).with_anchor(Anchor::Middle);
            footer.push_str(&text_element(
                [bx + len_px / 2.0, by + 22.0],
                &label,
                &style,
            ));
            x = bx + len_px + 28.0;
            footer_h = footer_h.max(44.0);
        }
        if !self.legend.is_empty() {
            let style = TextStyle {
                halo: false,
                ..TextStyle::label(13.0).with_anchor(Anchor::Start)
            };
            let col_w = self
                .legend
                .iter()
                .map(|e| 26.0 + text_width_px(&e.label, style.size_px, false) * 1.1 + 24.0)
                .fold(120.0, f64::max);
            let avail = (w - m - x - 16.0).max(col_w);
            let cols = ((avail / col_w).floor() as usize).clamp(1, self.legend.len());
            let rows = self.legend.len().div_ceil(cols);
            let row_h = 22.0;
            let box_w = cols as f64 * col_w + 16.0;
            let box_h = rows as f64 * row_h + 12.0;
            let _ = writeln!(
                footer,
                r##"<rect x="{}" y="{}" width="{}" height="{}" rx="4" fill="#ffffff" stroke="#999999" stroke-width="1"/>"##,
                num(x),
                num(y),
                num(box_w),
                num(box_h)
            );
            for (i, e) in self.legend.iter().enumerate() {
                let (r, c) = (i / cols, i % cols);
                let ex = x + 8.0 + c as f64 * col_w;
                let ey = y + 6.0 + r as f64 * row_h + row_h / 2.0;
                footer.push_str(&swatch_element(&e.swatch, [ex, ey]));
                footer.push_str(&text_element([ex + 26.0, ey], &e.label, &style));
            }
            footer_h = footer_h.max(box_h);
        }
        let height = if footer_h > 0.0 {
            y + footer_h + m * 0.75
        } else {
            self.map_bottom_px + m
        };

        let mut out = String::new();
        let _ = writeln!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{wi}" height="{hi}" viewBox="0 0 {wi} {hi}" font-family="{FONT_FAMILY}">"#,
            wi = w.round() as u64,
            hi = height.ceil() as u64,
        );
        let _ = writeln!(
            out,
            r##"<rect x="0" y="0" width="100%" height="100%" fill="#ffffff"/>"##
        );
        out.push_str("<g id=\"shapes\">\n");
        out.push_str(&self.shapes);
        out.push_str("</g>\n<g id=\"labels\">\n");
        out.push_str(&self.labels);
        out.push_str("</g>\n");
        if let Some((title, subtitle)) = &self.title {
            out.push_str("<g id=\"title\">\n");
            let ty = m + 12.0;
            let style = TextStyle {
                halo: false,
                ..TextStyle::label(22.0).bold().with_anchor(Anchor::Start)
            };
            out.push_str(&text_element([m, ty], title, &style));
            if let Some(sub) = subtitle {
                let sx = m + text_width_px(title, 22.0, true) + 16.0;
                let style = TextStyle {
                    halo: false,
                    ..TextStyle::label(14.0)
                        .with_color(Rgb(100, 100, 100))
                        .with_anchor(Anchor::Start)
                };
                out.push_str(&text_element([sx, ty + 2.0], sub, &style));
            }
            out.push_str("</g>\n");
        }
        if !footer.is_empty() {
            out.push_str("<g id=\"legend\">\n");
            out.push_str(&footer);
            out.push_str("</g>\n");
        }
        out.push_str("</svg>\n");
        out
    }
}

fn swatch_element(swatch: &Swatch, center_left_px: [f64; 2]) -> String {
    let [x, y] = center_left_px;
    match swatch {
        Swatch::Area { fill, stroke } => {
            format!(
                r#"<rect x="{}" y="{}" width="18" height="14" fill="{fill}" stroke="{stroke}" stroke-width="1"/>"#,
                num(x),
                num(y - 7.0)
            ) + "\n"
        }
        Swatch::Line { color, width_px } => {
            format!(
                r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="{color}" stroke-width="{}"/>"#,
                num(x),
                num(y),
                num(x + 18.0),
                num(y),
                num(*width_px)
            ) + "\n"
        }
        Swatch::Dot { color } => {
            format!(
                r##"<circle cx="{}" cy="{}" r="5" fill="{color}" stroke="#ffffff" stroke-width="1"/>"##,
                num(x + 9.0),
                num(y)
            ) + "\n"
        }
        Swatch::Ring { color } => {
            format!(
                r##"<circle cx="{}" cy="{}" r="5" fill="#ffffff" stroke="{color}" stroke-width="3"/>"##,
                num(x + 9.0),
                num(y)
            ) + "\n"
        }
    }
}

/// A `<text>` element, vertically centred on `pos_px[1]`. The halo is a white copy with a wide
/// white outline drawn first, so a label stays readable over lines and fills. Bold is drawn
/// as a thin outline in the text colour: only the regular face is bundled and resvg does not
/// synthesise bold.
fn text_element(pos_px: [f64; 2], text: &str, style: &TextStyle) -> String {
    let anchor = match style.anchor {
        Anchor::Start => "start",
        Anchor::Middle => "middle",
        Anchor::End => "end",
    };
    // Baseline about 0.36 em below the vertical centre of lower/upper-case text.
    let baseline = pos_px[1] + style.size_px * 0.36;
    let head = format!(
        r#"<text x="{}" y="{}" font-size="{}" text-anchor="{anchor}""#,
        num(pos_px[0]),
        num(baseline),
        num(style.size_px),
    );
    let body = xml_escape(text);
    let mut s = String::new();
    if style.halo {
        let _ = writeln!(
            s,
            r##"{head} fill="#ffffff" stroke="#ffffff" stroke-width="{}" stroke-linejoin="round">{body}</text>"##,
            num((style.size_px * 0.3).max(3.0))
        );
    }
    let _ = write!(s, r#"{head} fill="{}""#, style.color);
    if style.bold {
        let _ = write!(
            s,
            r#" stroke="{}" stroke-width="{}" stroke-linejoin="round""#,
            style.color,
            num(style.size_px * 0.05)
        );
    }
    let _ = writeln!(s, ">{body}</text>");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transform_flips_y_and_fits_width() {
        let c = Canvas::new(
            [0.0, 0.0, 10.0, 5.0],
            CanvasLayout {
                width_px: 1000,
                margin_px: 50.0,
                header_px: 0.0,
            },
        );
        let tf = c.transform();
        assert_eq!(tf.px_per_m, 90.0);
        assert_eq!(tf.point([0.0, 5.0]), [50.0, 50.0]);
        assert_eq!(tf.point([10.0, 0.0]), [950.0, 500.0]);
        // World up is image up.
        assert!(tf.point([0.0, 1.0])[1] < tf.point([0.0, 0.0])[1]);
    }

    #[test]
    fn numbers_are_fixed_and_never_negative_zero() {
        assert_eq!(num(-0.001), "0.00");
        assert_eq!(num(1.0 / 3.0), "0.33");
        assert_eq!(num(f64::NAN), "0");
    }

    #[test]
    fn escapes_markup() {
        assert_eq!(
            xml_escape("a<b & \"c\" 'd'>"),
            "a&lt;b &amp; &quot;c&quot; &apos;d&apos;&gt;"
        );
    }

    #[test]
    fn optional_label_is_skipped_when_it_would_overlap() {
        let mut c = Canvas::new([0.0, 0.0, 10.0, 10.0], CanvasLayout::default());
        let st = TextStyle::label(12.0);
        let m = Anchor::Middle;
        assert_eq!(
            c.place_label(&[([100.0, 100.0], m)], "first", &st, false),
            Some(0)
        );
        assert_eq!(
            c.place_label(&[([102.0, 101.0], m)], "second", &st, false),
            None
        );
        // A free second candidate is used instead.
        let two = [([102.0, 101.0], m), ([100.0, 200.0], m)];
        assert_eq!(c.place_label(&two, "second", &st, false), Some(1));
        // A required label goes to its first candidate even when taken.
        assert_eq!(
            c.place_label(&[([100.0, 100.0], m)], "third", &st, true),
            Some(0)
        );
        // Off the picture counts as taken.
        assert_eq!(
            c.place_label(&[([1.0, 300.0], m)], "edge", &st, false),
            None
        );
        assert!(c.finish().contains(">third</text>"));
    }

    #[test]
    fn bad_bounds_still_give_a_document() {
        let c = Canvas::new([f64::NAN, 0.0, 1.0, 1.0], CanvasLayout::default());
        assert!(c.px_per_m().is_finite() && c.px_per_m() > 0.0);
        assert!(c.finish().starts_with("<svg"));
    }
}
