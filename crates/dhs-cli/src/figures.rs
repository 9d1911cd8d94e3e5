//! SVG figures drawn with plotters: the network and its reduced graph, and time series.
//!
//! Every function returns the SVG text; the caller writes it (atomically).

use std::collections::BTreeMap;

use anyhow::anyhow;
use dhs_graph::{Network, NodeId, NodeKind, ReducedGraph};
use plotters::prelude::*;

const STATION: RGBColor = RGBColor(0xf4, 0xa5, 0x82);
const LOAD: RGBColor = RGBColor(0xfd, 0xd8, 0x35);
const JUNCTION: RGBColor = RGBColor(0xbd, 0xbd, 0xbd);
const DELAYED: RGBColor = RGBColor(0xd6, 0x27, 0x28);

/// Layout of the network for drawing: x is the shortest supply distance from the station,
/// y comes from a tidy layout of the shortest-path tree (leaves in depth-first order by id,
/// a parent at the mean of its children). Nodes no supply path reaches go to the far right.
fn layout(net: &Network, reduced: &ReducedGraph) -> BTreeMap<NodeId, (f64, f64)> {
    let dist: BTreeMap<NodeId, Option<f64>> = reduced.distances_m().collect();
    let max_d = dist.values().flatten().fold(0.0_f64, |a, &b| a.max(b));
    // Shortest-path tree parent: an upstream neighbour j with d(j) + L = d(i).
    let mut children: BTreeMap<NodeId, Vec<NodeId>> = BTreeMap::new();
    let mut has_parent = BTreeMap::new();
    for node in net.nodes() {
        let Some(di) = dist[&node.id] else { continue };
        if node.id == net.station() {
            continue;
        }
        let parent = net
            .pipes()
            .iter()
            .flat_map(|p| {
                let fwd = (p.to == node.id).then_some(p.from);
                let back = (p.bidirectional && p.from == node.id).then_some(p.to);
                fwd.into_iter().chain(back).map(move |j| (j, p.length_m))
            })
            .filter(|&(j, len)| dist[&j].is_some_and(|dj| (dj + len - di).abs() < 1e-6))
            .map(|(j, _)| j)
            .min();
        if let Some(parent) = parent {
            children.entry(parent).or_default().push(node.id);
            has_parent.insert(node.id, parent);
        }
    }
    for list in children.values_mut() {
        list.sort();
    }
    let mut pos = BTreeMap::new();
    let mut next_leaf = 0.0;
    fn place(
        id: NodeId,
        children: &BTreeMap<NodeId, Vec<NodeId>>,
        dist: &BTreeMap<NodeId, Option<f64>>,
        next_leaf: &mut f64,
        pos: &mut BTreeMap<NodeId, (f64, f64)>,
    ) -> f64 {
        let y = match children.get(&id) {
            Some(list) if !list.is_empty() => {
                let ys: Vec<f64> =
                    list.iter().map(|&c| place(c, children, dist, next_leaf, pos)).collect();
                ys.iter().sum::<f64>() / ys.len() as f64
            }
            _ => {
                let y = *next_leaf;
                *next_leaf += 1.0;
                y
            }
        };
        pos.insert(id, (dist[&id].unwrap_or(0.0), y));
        y
    }
    place(net.station(), &children, &dist, &mut next_leaf, &mut pos);
    for node in net.nodes() {
        pos.entry(node.id).or_insert_with(|| {
            let y = next_leaf;
            next_leaf += 1.0;
            (max_d * 1.1 + 1.0, y)
        });
    }
    pos
}

fn node_color(net: &Network, id: NodeId) -> RGBColor {
    match net.node(id).map(|n| n.kind) {
        Some(NodeKind::Station) => STATION,
        Some(NodeKind::Load(_)) => LOAD,
        _ => JUNCTION,
    }
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow!("drawing figure: {e:?}")
}

/// Draws a directed edge from `a` to `b` (pixel coordinates), stopping `r` pixels short of
/// the node centres, with an arrow head at `b`.
fn arrow(area: &Area<'_>, a: (i32, i32), b: (i32, i32), r: f64, color: RGBColor, heads: bool) {
    let (dx, dy) = (f64::from(b.0 - a.0), f64::from(b.1 - a.1));
    let len = (dx * dx + dy * dy).sqrt().max(1e-9);
    let (ux, uy) = (dx / len, dy / len);
    let p =
        |x: i32, y: i32, s: f64| ((f64::from(x) + ux * s) as i32, (f64::from(y) + uy * s) as i32);
    let start = p(a.0, a.1, r);
    let end = p(b.0, b.1, -r);
    let style = ShapeStyle::from(&color).stroke_width(2);
    let _ = area.draw(&PathElement::new(vec![start, end], style));
    let head = |tip: (i32, i32), sx: f64, sy: f64| {
        let (bx, by) = (f64::from(tip.0) - sx * 10.0, f64::from(tip.1) - sy * 10.0);
        vec![
            tip,
            ((bx - sy * 5.0) as i32, (by + sx * 5.0) as i32),
            ((bx + sy * 5.0) as i32, (by - sx * 5.0) as i32),
        ]
    };
    let _ = area.draw(&Polygon::new(head(end, ux, uy), color.filled()));
    if heads {
        let _ = area.draw(&Polygon::new(head(start, -ux, -uy), color.filled()));
    }
}

/// Two panels: the network in supply direction (pipes labelled with their length) and the
/// reduced graph of `eq:reducededge` on the same positions (delayed edges in red).
pub fn graphs_svg(net: &Network, reduced: &ReducedGraph) -> anyhow::Result<String> {
    let pos = layout(net, reduced);
    let (w, h) = (1200u32, 520u32);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let panels = root.split_evenly((1, 2));
        let max_x = pos.values().map(|p| p.0).fold(1.0_f64, f64::max);
        let max_y = pos.values().map(|p| p.1).fold(0.0_f64, f64::max);
        let to_px = |(x, y): (f64, f64)| -> (i32, i32) {
            let px = 40.0 + x / max_x * (f64::from(w) / 2.0 - 80.0);
            let py = 70.0 + if max_y > 0.0 { y / max_y * (f64::from(h) - 130.0) } else { 0.0 };
            (px as i32, py as i32)
        };
        let font = ("sans-serif", 14).into_font();
        let title = ("sans-serif", 18).into_font();
        for (panel_idx, area) in panels.iter().enumerate() {
            let caption = if panel_idx == 0 {
                format!("{}: network (supply direction)", net.name())
            } else {
                format!("{}: reduced graph (eq:reducededge)", net.name())
            };
            area.draw(&Text::new(caption, (20, 15), title.clone())).map_err(plot_err)?;
            area.draw(&Text::new(
                "x: shortest supply distance from the station",
                (20, h as i32 - 25),
                font.clone(),
            ))
            .map_err(plot_err)?;
            if panel_idx == 0 {
                for pipe in net.pipes() {
                    let (a, b) = (to_px(pos[&pipe.from]), to_px(pos[&pipe.to]));
                    arrow(area, a, b, 14.0, BLACK, pipe.bidirectional);
                    let mid = ((a.0 + b.0) / 2 + 4, (a.1 + b.1) / 2 - 14);
                    area.draw(&Text::new(format!("{:.0} m", pipe.length_m), mid, font.clone()))
                        .map_err(plot_err)?;
                }
            } else {
                for &(i, j) in reduced.edges() {
                    let color = if reduced.is_delayed(i, j) { DELAYED } else { BLACK };
                    arrow(area, to_px(pos[&i]), to_px(pos[&j]), 14.0, color, false);
                }
            }
            for node in net.nodes() {
                if panel_idx == 1 && !node.is_significant() {
                    continue;
                }
                let c = to_px(pos[&node.id]);
                area.draw(&Circle::new(c, 13, node_color(net, node.id).filled()))
                    .map_err(plot_err)?;
                area.draw(&Circle::new(c, 13, BLACK.stroke_width(1))).map_err(plot_err)?;
                let label = node.id.to_string();
                area.draw(&Text::new(label, (c.0 - 4, c.1 - 7), font.clone())).map_err(plot_err)?;
            }
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// One named line of a time-series panel: (x, y) points.
pub struct Series {
    /// The legend entry.
    pub name: String,
    /// The (x, y) points.
    pub points: Vec<(f64, f64)>,
    /// Draw as a thin black bound line instead of a coloured series.
    pub bound: bool,
}

/// One panel of [`timeseries_svg`]: a title, axis labels and its series.
pub struct Panel {
    /// The panel title.
    pub title: String,
    /// The x axis label.
    pub x_label: String,
    /// The y axis label.
    pub y_label: String,
    /// The lines of the panel.
    pub series: Vec<Series>,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xe6, 0xb8, 0x00),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x8c, 0x56, 0x4b),
    RGBColor(0x17, 0xbe, 0xcf),
];

/// Panels stacked vertically, each a line chart with a legend. Empty panels are skipped.
pub fn timeseries_svg(panels: &[Panel]) -> anyhow::Result<String> {
    line_panels_svg(panels, false)
}

/// As [`timeseries_svg`], with a marker on every point and the y axis from zero (at least 0.1
/// high): trade-off curves of non-negative quantities over a few settings, where a series may
/// be a single point.
pub fn curves_svg(panels: &[Panel]) -> anyhow::Result<String> {
    line_panels_svg(panels, true)
}

fn line_panels_svg(panels: &[Panel], markers: bool) -> anyhow::Result<String> {
    let panels: Vec<&Panel> =
        panels.iter().filter(|p| p.series.iter().any(|s| !s.points.is_empty())).collect();
    let (w, h_panel) = (1000u32, 260u32);
    let mut svg = String::new();
    {
        let h = h_panel * panels.len().max(1) as u32;
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            let pts = panel.series.iter().flat_map(|s| s.points.iter());
            let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
            for &(x, y) in pts.filter(|p| p.0.is_finite() && p.1.is_finite()) {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
            if x1 <= x0 {
                x1 = x0 + 1.0;
            }
            if markers {
                // Trade-off curves of non-negative quantities: the axis from zero, not
                // collapsed when every point is on it.
                (y0, y1) = (y0.min(0.0), y1.max(y0.min(0.0) + 0.1));
            }
            let pad = ((y1 - y0) * 0.05).max(1e-6);
            let (y0, y1) = (y0 - pad, y1 + pad);
            // Markers at the edges stay inside the plot.
            let (x0, x1) = if markers {
                let pad = (x1 - x0) * 0.04;
                (x0 - pad, x1 + pad)
            } else {
                (x0, x1)
            };
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(56)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc(panel.x_label.as_str())
                .y_desc(panel.y_label.as_str())
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(plot_err)?;
            let mut color_idx = 0;
            for series in &panel.series {
                let style = if series.bound {
                    BLACK.stroke_width(1)
                } else {
                    let c = PALETTE[color_idx % PALETTE.len()];
                    color_idx += 1;
                    c.stroke_width(2)
                };
                let size = if markers && !series.bound { 4 } else { 0 };
                let line = LineSeries::new(series.points.iter().copied(), style).point_size(size);
                let drawn = chart.draw_series(line).map_err(plot_err)?;
                // Unnamed series (a second bound line) stay out of the legend.
                if !series.name.is_empty() {
                    drawn
                        .label(series.name.as_str())
                        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
                }
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}

/// One bar of [`bars_svg`]: a value with an interval (e.g. a mean and its confidence interval).
pub struct Bar {
    /// The row label.
    pub name: String,
    /// The value (positive).
    pub value: f64,
    /// The lower end of the interval (positive).
    pub lower: f64,
    /// The upper end of the interval (positive).
    pub upper: f64,
}

/// Horizontal bars on a logarithmic value axis (times spanning nanoseconds to seconds), one
/// row per bar with its name, the interval drawn as a whisker. Values must be positive.
pub fn bars_svg(title: &str, x_label: &str, bars: &[Bar]) -> anyhow::Result<String> {
    if let Some(b) = bars.iter().find(|b| !(b.lower > 0.0 && b.value > 0.0 && b.upper > 0.0)) {
        return Err(anyhow!("bar `{}`: values must be positive for a log axis", b.name));
    }
    let n = bars.len().max(1);
    let lo = bars.iter().map(|b| b.lower.min(b.value)).fold(f64::MAX, f64::min);
    let hi = bars.iter().map(|b| b.upper.max(b.value)).fold(f64::MIN, f64::max);
    let (lo, hi) = if bars.is_empty() { (1e-9, 1.0) } else { (lo / 3.0, hi * 3.0) };
    let names: Vec<String> = bars.iter().map(|b| b.name.clone()).collect();
    let longest = names.iter().map(|s| s.chars().count()).max().unwrap_or(4) as u32;
    let (w, h) = (1000u32, 80 + 28 * n as u32);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let label_fmt = |y: &f64| {
            let i = y.round();
            if (y - i).abs() < 1e-6 && i >= 0.0 {
                names.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(32)
            .y_label_area_size((7 * longest + 16).min(w / 2))
            .build_cartesian_2d((lo..hi).log_scale(), -0.5..(n as f64 - 0.5))
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_labels(n)
            .y_label_formatter(&label_fmt)
            // Decades as 1e-5 etc., not the float noise of the log axis' key points.
            .x_label_formatter(&|x: &f64| format!("{x:.0e}"))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(plot_err)?;
        for (i, b) in bars.iter().enumerate() {
            let y = i as f64;
            let color = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(lo, y - 0.35), (b.value, y + 0.35)],
                    color.mix(0.7).filled(),
                )))
                .map_err(plot_err)?;
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(b.lower, y), (b.upper, y)],
                    BLACK.stroke_width(2),
                )))
                .map_err(plot_err)?;
            for x in [b.lower, b.upper] {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        vec![(x, y - 0.15), (x, y + 0.15)],
                        BLACK.stroke_width(2),
                    )))
                    .map_err(plot_err)?;
            }
        }
        root.present().map_err(plot_err)?;
    }
    Ok(svg)
}
