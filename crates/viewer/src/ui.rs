//! The egui panels: scene (open a model or scene file, reload, messages), simulation (pause,
//! single step, time scale, substeps, gravity, reset), supervisor (active controller, live
//! bids as bars, weights as sliders, goal, a scrolling timeline plot of bids and switches),
//! push (body, direction, impulse, the button), character (mass, COM height, distance to the
//! support edge), display (overlay toggles, camera), performance (physics, controllers and
//! render times with a small plot).
//!
//! The panels read and change the [`ViewerSession`] and the [`ViewState`]; they run on any
//! `egui::Context`, with or without a window (the tests run them headless).

use std::collections::VecDeque;

use egui::{Color32, Pos2, Rect, Stroke, Ui};
use glam::Vec3;
use marionette_controllers::Goal;
use marionette_controllers::supervisor::Bid;

use crate::camera::OrbitCamera;
use crate::overlay::Overlays;
use crate::session::{Source, ViewerSession};
use crate::tool::PushDrag;

/// One series of the performance plot: which time of a frame.
type Series = fn(&crate::session::FrameSample) -> f32;

/// Seconds of bids the timeline plot shows.
pub const TIMELINE_S: f32 = 10.0;

/// The window's state that is not the simulation's: overlays, camera, fields being edited,
/// the push being aimed, the bid history of the timeline plot.
pub struct ViewState {
    /// What the physics layer shows.
    pub overlays: Overlays,
    /// The camera.
    pub camera: OrbitCamera,
    /// The path field of the scene panel.
    pub path: String,
    /// The character the supervisor and character panels show.
    pub character: usize,
    /// The push being aimed with the mouse.
    pub drag: Option<PushDrag>,
    /// Live bids of the shown character (refreshed each frame by [`ViewState::sample_bids`]).
    pub bids: Vec<Bid>,
    /// Timeline: simulated time and every controller's effective bid, oldest first.
    pub bid_history: VecDeque<(f32, Vec<f32>)>,
    /// The generation of the session the history belongs to.
    history_generation: u64,
    /// Frames per second of the window (smoothed).
    pub fps: f32,
    /// The part of the window left to the scene by the panels, `[x, y, width, height]` in
    /// physical pixels (set by [`panels`]); `None` before the first frame.
    pub viewport: Option<[f32; 4]>,
}

impl ViewState {
    /// A view of `session`: camera on its first character.
    pub fn new(session: &ViewerSession) -> ViewState {
        let mut v = ViewState {
            overlays: Overlays::default(),
            camera: OrbitCamera::looking_at(Vec3::new(0.0, 0.9, 0.0), Vec3::Z),
            path: session.source.label(),
            character: 0,
            drag: None,
            bids: Vec::new(),
            bid_history: VecDeque::new(),
            history_generation: session.generation,
            fps: 0.0,
            viewport: None,
        };
        v.reset_camera(session);
        v
    }

    /// The point the camera follows: the shown character's COM, lowered to the chest.
    pub fn follow_point(&self, session: &ViewerSession) -> Option<Vec3> {
        let sup = session.sim.supervisor(self.character).ok()?;
        let com = sup.state().com;
        Some(Vec3::new(
            com.x,
            0.85 * com.y + 0.15 * session.floor_y.unwrap_or(0.0),
            com.z,
        ))
    }

    /// The viewport's origin and size (pixels), or the whole `window` size.
    pub fn viewport_or(&self, window: glam::Vec2) -> (glam::Vec2, glam::Vec2) {
        match self.viewport {
            Some([x, y, w, h]) if w >= 1.0 && h >= 1.0 => {
                (glam::Vec2::new(x, y), glam::Vec2::new(w, h))
            }
            _ => (glam::Vec2::ZERO, window),
        }
    }

    /// The camera in front of the shown character, following it.
    pub fn reset_camera(&mut self, session: &ViewerSession) {
        let facing = session
            .sim
            .supervisor(self.character)
            .map(|s| s.character().facing())
            .unwrap_or(Vec3::Z);
        let target = self
            .follow_point(session)
            .unwrap_or(Vec3::new(0.0, 0.9, 0.0));
        self.camera = OrbitCamera::looking_at(target, facing);
        // Several characters: look at their middle from far enough to see them all, and do
        // not follow one of them.
        let coms: Vec<Vec3> = (0..session.sim.characters.len())
            .filter_map(|i| session.sim.supervisor(i).ok().map(|s| s.state().com))
            .filter(|c| c.is_finite())
            .collect();
        if coms.len() > 1 {
            let mean = coms.iter().copied().sum::<Vec3>() / coms.len() as f32;
            let spread = coms
                .iter()
                .map(|c| Vec3::new(c.x - mean.x, 0.0, c.z - mean.z).length())
                .fold(0.0f32, f32::max);
            self.camera.target = Vec3::new(mean.x, target.y, mean.z);
            self.camera.distance =
                (self.camera.distance + 2.5 * spread).min(OrbitCamera::DISTANCE_RANGE.1);
            self.camera.follow = false;
        }
    }

    /// Reads the shown character's live bids and appends them to the timeline.
    pub fn sample_bids(&mut self, session: &mut ViewerSession) {
        if self.history_generation != session.generation {
            self.bid_history.clear();
            self.history_generation = session.generation;
            self.character = 0;
        }
        if self.character >= session.sim.characters.len() {
            self.character = 0;
        }
        self.bids = session.sim.current_bids(self.character).unwrap_or_default();
        let t = session.sim.time;
        if self.bid_history.back().is_some_and(|(last, _)| *last > t) {
            // Reset or reload: time went back.
            self.bid_history.clear();
        }
        if self.bid_history.back().is_none_or(|(last, _)| *last < t) {
            self.bid_history
                .push_back((t, self.bids.iter().map(|b| b.effective).collect()));
        }
        while self
            .bid_history
            .front()
            .is_some_and(|(first, _)| t - first > TIMELINE_S)
        {
            self.bid_history.pop_front();
        }
    }
}

/// Distinct colours for controllers, by index.
pub fn controller_color(i: usize) -> Color32 {
    const C: [Color32; 6] = [
        Color32::from_rgb(150, 150, 160),
        Color32::from_rgb(90, 200, 110),
        Color32::from_rgb(240, 170, 60),
        Color32::from_rgb(90, 160, 240),
        Color32::from_rgb(220, 90, 200),
        Color32::from_rgb(230, 80, 80),
    ];
    C[i % C.len()]
}

/// Draws every panel on the right of `ui`.
pub fn panels(ui: &mut Ui, session: &mut ViewerSession, view: &mut ViewState) {
    egui::Panel::right("marionette-panels")
        .resizable(true)
        .default_size(330.0)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                scene_panel(ui, session, view);
                simulation_panel(ui, session, view);
                supervisor_panel(ui, session, view);
                push_panel(ui, session, view);
                character_panel(ui, session, view);
                display_panel(ui, session, view);
                performance_panel(ui, session, view);
            });
        });
    let free = ui.available_rect_before_wrap();
    let ppp = ui.ctx().pixels_per_point();
    view.viewport = Some([
        free.left() * ppp,
        free.top() * ppp,
        free.width() * ppp,
        free.height() * ppp,
    ]);
}

fn scene_panel(ui: &mut Ui, session: &mut ViewerSession, view: &mut ViewState) {
    egui::CollapsingHeader::new("Scene")
        .default_open(true)
        .show(ui, |ui| {
            ui.label(format!("showing: {}", session.source.label()));
            ui.horizontal(|ui| {
                ui.add(egui::TextEdit::singleline(&mut view.path).desired_width(200.0))
                    .on_hover_text("`humanoid`, a .glb / .gltf model, or a .toml scene file");
                if ui.button("Open").clicked() {
                    let source = Source::from_arg(view.path.trim());
                    if session.load(source).is_ok() {
                        view.reset_camera(session);
                    }
                }
            });
            if ui
                .button("Reload files")
                .on_hover_text("reads the model, limits, properties and scene files again")
                .clicked()
            {
                let _ = session.reload();
            }
            if let Some(m) = &session.message {
                let color = if m.error {
                    Color32::from_rgb(255, 110, 110)
                } else {
                    Color32::from_rgb(150, 220, 150)
                };
                ui.colored_label(color, &m.text);
            }
        });
}

fn simulation_panel(ui: &mut Ui, session: &mut ViewerSession, view: &mut ViewState) {
    egui::CollapsingHeader::new("Simulation")
        .default_open(true)
        .show(ui, |ui| {
            ui.label(format!(
                "t = {:.2} s, frame {} (dt {:.1} ms)",
                session.sim.time,
                session.frames(),
                session.sim.dt * 1000.0
            ));
            ui.horizontal(|ui| {
                let label = if session.paused { "Run" } else { "Pause" };
                if ui.button(label).on_hover_text("space").clicked() {
                    session.paused = !session.paused;
                }
                if ui.button("Step").on_hover_text("period").clicked() {
                    session.paused = true;
                    session.step_once();
                }
                if ui
                    .button("Reset")
                    .on_hover_text("back to the start")
                    .clicked()
                    && session.reset().is_ok()
                {
                    view.bid_history.clear();
                }
            });
            ui.add(egui::Slider::new(&mut session.time_scale, 0.05..=4.0).text("time scale"));
            let mut substeps = session.sim.physics.settings.substeps;
            if ui
                .add(egui::Slider::new(&mut substeps, 1..=32).text("substeps"))
                .changed()
            {
                session.set_substeps(substeps);
            }
            let mut g = session.sim.physics.settings.gravity.y;
            if ui
                .add(egui::Slider::new(&mut g, -20.0..=0.0).text("gravity (m/s^2)"))
                .changed()
            {
                let mut gravity = session.sim.physics.settings.gravity;
                gravity.y = g;
                session.set_gravity(gravity);
            }
        });
}

fn supervisor_panel(ui: &mut Ui, session: &mut ViewerSession, view: &mut ViewState) {
    egui::CollapsingHeader::new("Supervisor")
        .default_open(true)
        .show(ui, |ui| {
            let count = session.sim.characters.len();
            if count > 1 {
                ui.add(egui::Slider::new(&mut view.character, 0..=count - 1).text("character"));
            }
            let clips: Vec<String> = session
                .characters
                .get(view.character)
                .map(|c| c.model.animations.iter().map(|a| a.name.clone()).collect())
                .unwrap_or_default();
            let Ok(mut sup) = session.sim.supervisor_mut(view.character) else {
                ui.label("no character");
                return;
            };
            ui.label(format!(
                "{}: active {}",
                sup.character().name,
                sup.active_name()
            ));
            let max_bid = view.bids.iter().map(|b| b.effective).fold(1.0f32, f32::max);
            for (i, b) in view.bids.iter().enumerate() {
                let text = format!(
                    "{} {:.2} = {:.2} x {:.2}{}",
                    b.controller,
                    b.effective,
                    b.weight,
                    b.bid,
                    if b.cooling_down {
                        " (cooling down)"
                    } else {
                        ""
                    }
                );
                ui.add(
                    egui::ProgressBar::new((b.effective / max_bid).clamp(0.0, 1.0))
                        .fill(controller_color(i))
                        .text(text),
                );
            }
            ui.label("weights");
            for name in sup.names() {
                let mut w = sup.weight(&name).unwrap_or(1.0);
                if ui
                    .add(egui::Slider::new(&mut w, 0.0..=5.0).text(name.as_str()))
                    .changed()
                {
                    let _ = sup.set_weight(&name, w);
                }
            }
            // The clips are offered as goals when a pose tracker is there to follow them.
            let tracking = sup.names().iter().any(|n| n == "pose_tracking");
            let mut goal = sup.goal().clone();
            egui::ComboBox::from_label("goal")
                .selected_text(format!("{goal:?}"))
                .show_ui(ui, |ui| {
                    ui.selectable_value(&mut goal, Goal::Stand, "Stand");
                    ui.selectable_value(&mut goal, Goal::LieStill, "LieStill");
                    if tracking {
                        for clip in &clips {
                            let follow = Goal::FollowAnimation { name: clip.clone() };
                            ui.selectable_value(&mut goal, follow, format!("Follow '{clip}'"));
                        }
                    }
                });
            if goal != *sup.goal() {
                sup.set_goal(goal);
            }
            let switches: Vec<(f32, String)> = sup
                .timeline()
                .switches
                .iter()
                .map(|r| (r.time, format!("{} -> {}", r.previous, r.winner)))
                .collect();
            let names = sup.names();
            drop(sup);
            timeline_plot(ui, session.sim.time, &view.bid_history, &switches, &names);
        });
}

/// The bids of the last [`TIMELINE_S`] seconds as lines, switches as vertical marks.
fn timeline_plot(
    ui: &mut Ui,
    now: f32,
    history: &VecDeque<(f32, Vec<f32>)>,
    switches: &[(f32, String)],
    names: &[String],
) {
    let width = ui.available_width().max(100.0);
    let (rect, _) = ui.allocate_exact_size(egui::vec2(width, 90.0), egui::Sense::hover());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, egui::CornerRadius::ZERO, Color32::from_gray(25));
    let max = history
        .iter()
        .flat_map(|(_, b)| b.iter().copied())
        .fold(1.0f32, f32::max);
    let start = now - TIMELINE_S;
    let to_screen = |t: f32, v: f32| {
        Pos2::new(
            rect.left() + (t - start) / TIMELINE_S * rect.width(),
            rect.bottom() - 4.0 - (v / max).clamp(0.0, 1.0) * (rect.height() - 8.0),
        )
    };
    for (t, label) in switches.iter().filter(|(t, _)| *t >= start) {
        let x = to_screen(*t, 0.0).x;
        painter.line_segment(
            [Pos2::new(x, rect.top()), Pos2::new(x, rect.bottom())],
            Stroke::new(1.0, Color32::from_rgb(255, 80, 80)),
        );
        // The label on the side with room.
        let (at, align) = if x > rect.center().x {
            (
                Pos2::new(x - 2.0, rect.top() + 2.0),
                egui::Align2::RIGHT_TOP,
            )
        } else {
            (Pos2::new(x + 2.0, rect.top() + 2.0), egui::Align2::LEFT_TOP)
        };
        painter.text(
            at,
            align,
            label,
            egui::FontId::proportional(10.0),
            Color32::from_gray(220),
        );
    }
    for (i, _) in names.iter().enumerate() {
        let points: Vec<Pos2> = history
            .iter()
            .filter_map(|(t, b)| b.get(i).map(|v| to_screen(*t, *v)))
            .collect();
        if points.len() >= 2 {
            painter.line(points, Stroke::new(1.5, controller_color(i)));
        }
    }
    ui.horizontal_wrapped(|ui| {
        for (i, n) in names.iter().enumerate() {
            ui.colored_label(controller_color(i), n);
        }
        ui.label(format!("(last {TIMELINE_S:.0} s; red: switches)"));
    });
}

fn push_panel(ui: &mut Ui, session: &mut ViewerSession, view: &mut ViewState) {
    egui::CollapsingHeader::new("Push")
        .default_open(true)
        .show(ui, |ui| {
            ui.label("drag from a body with the left button to aim, release to push");
            let parts = session
                .sim
                .supervisor(view.character)
                .map(|s| s.character().part_names.clone())
                .unwrap_or_default();
            egui::ComboBox::from_label("body")
                .selected_text(session.push.body.clone())
                .show_ui(ui, |ui| {
                    for p in &parts {
                        ui.selectable_value(&mut session.push.body, p.clone(), p);
                    }
                });
            ui.add(
                egui::Slider::new(&mut session.push.direction_deg, 0.0..=359.0)
                    .text("direction (deg, 0 = from behind)"),
            );
            ui.add(
                egui::Slider::new(&mut session.push.impulse_ns, 0.0..=150.0).text("impulse (N s)"),
            );
            ui.add(egui::Slider::new(&mut session.push.duration, 0.02..=1.0).text("duration (s)"));
            if ui.button("Push").clicked() {
                let _ = session.push_button(view.character);
            }
            if let Some(d) = &view.drag {
                ui.label(format!("aiming: {:.1} N s", d.impulse().length()));
            }
            if let Some(sel) = session.selected
                && let Some((_, name)) = session.body(sel)
            {
                ui.label(format!("selected: character {} {name}", sel.character));
            }
        });
}

fn character_panel(ui: &mut Ui, session: &mut ViewerSession, view: &mut ViewState) {
    egui::CollapsingHeader::new("Character")
        .default_open(true)
        .show(ui, |ui| {
            let Ok(sup) = session.sim.supervisor(view.character) else {
                return;
            };
            let s = sup.state();
            egui::Grid::new("character-grid").show(ui, |ui| {
                ui.label("mass");
                ui.label(format!("{:.1} kg", s.mass));
                ui.end_row();
                ui.label("COM height");
                ui.label(format!("{:.3} m", s.com_height));
                ui.end_row();
                ui.label("COM speed");
                ui.label(format!("{:.3} m/s", s.com_velocity.length()));
                ui.end_row();
                ui.label("COM to support edge");
                if s.support.is_empty() {
                    ui.label("no support");
                } else {
                    ui.label(format!("{:+.3} m", s.com_to_support_edge));
                }
                ui.end_row();
                ui.label("capture point to edge");
                if s.support.is_empty() {
                    ui.label("-");
                } else {
                    ui.label(format!("{:+.3} m", s.capture_point_to_support_edge));
                }
                ui.end_row();
                ui.label("trunk tilt");
                ui.label(format!("{:.1} deg", s.trunk_tilt.to_degrees()));
                ui.end_row();
                ui.label("largest joint gap");
                ui.label(format!("{:.1} mm", s.max_joint_separation * 1000.0));
                ui.end_row();
            });
        });
}

fn display_panel(ui: &mut Ui, session: &mut ViewerSession, view: &mut ViewState) {
    egui::CollapsingHeader::new("Display")
        .default_open(false)
        .show(ui, |ui| {
            let o = &mut view.overlays;
            ui.checkbox(&mut o.mesh, "skinned mesh");
            ui.checkbox(&mut o.hull_solids, "translucent hulls");
            ui.checkbox(&mut o.hull_wireframes, "hull wireframes (H)");
            ui.checkbox(&mut o.skeleton, "skeleton");
            ui.checkbox(&mut o.joints, "joint frames and limits");
            ui.checkbox(&mut o.contacts, "contacts");
            ui.checkbox(&mut o.com, "centre of mass");
            ui.checkbox(&mut o.support_polygon, "support polygon");
            ui.checkbox(&mut o.capture_point, "capture point");
            ui.separator();
            ui.checkbox(&mut view.camera.follow, "camera follows the character (F)");
            if ui.button("Reset camera (R)").clicked() {
                view.reset_camera(session);
            }
            ui.label("left drag: orbit / push a body; right or middle drag: pan; wheel: zoom");
        });
}

fn performance_panel(ui: &mut Ui, session: &mut ViewerSession, view: &mut ViewState) {
    egui::CollapsingHeader::new("Performance")
        .default_open(true)
        .show(ui, |ui| {
            let m = session.median_times();
            ui.label(format!(
                "median per frame: physics {:.2} ms, controllers {:.2} ms, render {:.2} ms; {:.0} fps",
                m.physics_ms, m.controllers_ms, m.render_ms, view.fps
            ));
            let width = ui.available_width().max(100.0);
            let (rect, _) = ui.allocate_exact_size(egui::vec2(width, 70.0), egui::Sense::hover());
            let painter = ui.painter_at(rect);
            painter.rect_filled(rect, egui::CornerRadius::ZERO, Color32::from_gray(25));
            let series: [(Series, Color32); 3] = [
                (|s| s.physics_ms, Color32::from_rgb(240, 170, 60)),
                (|s| s.controllers_ms, Color32::from_rgb(90, 200, 110)),
                (|s| s.render_ms, Color32::from_rgb(90, 160, 240)),
            ];
            let max = session
                .history
                .iter()
                .flat_map(|s| series.iter().map(move |(f, _)| f(s)))
                .fold(1.0f32, f32::max);
            let n = ViewerSession::HISTORY as f32;
            for (f, color) in series {
                let points: Vec<Pos2> = session
                    .history
                    .iter()
                    .enumerate()
                    .map(|(i, s)| {
                        Pos2::new(
                            rect.left() + i as f32 / n * rect.width(),
                            rect.bottom() - (f(s) / max).clamp(0.0, 1.0) * rect.height(),
                        )
                    })
                    .collect();
                if points.len() >= 2 {
                    painter.line(points, Stroke::new(1.0, color));
                }
            }
            ui.horizontal(|ui| {
                ui.colored_label(Color32::from_rgb(240, 170, 60), "physics");
                ui.colored_label(Color32::from_rgb(90, 200, 110), "controllers");
                ui.colored_label(Color32::from_rgb(90, 160, 240), "render");
                ui.label(format!("(top: {max:.1} ms)"));
            });
        });
}

/// The label of the push being aimed, drawn at the cursor.
pub fn drag_label(ui: &Ui, drag: &PushDrag, at: Pos2) {
    let painter = ui.painter();
    let text = format!("{:.1} N s", drag.impulse().length());
    let galley_pos = at + egui::vec2(14.0, -18.0);
    painter.rect_filled(
        Rect::from_min_size(galley_pos - egui::vec2(3.0, 2.0), egui::vec2(70.0, 18.0)),
        egui::CornerRadius::same(3),
        Color32::from_black_alpha(180),
    );
    painter.text(
        galley_pos,
        egui::Align2::LEFT_TOP,
        text,
        egui::FontId::proportional(14.0),
        Color32::from_rgb(255, 170, 60),
    );
}
