//! From the session to a frame: the meshes of what is loaded (each character's skin and
//! hulls, the scenery) uploaded once per load, and each frame's skinning matrices, shadows
//! and overlay lines. Shared by the window and the headless screenshot, so both draw the
//! same picture of the same state.

use glam::{Mat4, Vec2};

use crate::error::ViewerError;
use crate::overlay::{LineList, colors, draw_body, draw_overlays};
use crate::render::{
    BlobShadow, DrawMesh, FrameSettings, Gpu, MeshId, SKIN, SceneFrame, SceneRenderer,
};
use crate::session::ViewerSession;
use crate::shapes::{hull_mesh, hull_skinning, scenery_mesh};
use crate::ui::ViewState;

/// Colour of the translucent hulls.
pub const HULL: [f32; 4] = [0.35, 0.75, 1.0, 0.35];
/// Colour of the scenery.
pub const SCENERY: [f32; 4] = [0.62, 0.60, 0.56, 1.0];

/// The meshes of one loaded session on the GPU, and the per-frame scratch.
pub struct SceneMeshes {
    generation: u64,
    skins: Vec<MeshId>,
    hulls: Vec<MeshId>,
    scenery: Option<MeshId>,
    skinning: Vec<Vec<Mat4>>,
    hull_skinning: Vec<Vec<Mat4>>,
    /// Depth-tested lines of the frame.
    pub lines: LineList,
    /// Lines on top of everything.
    pub on_top: LineList,
}

impl SceneMeshes {
    /// Uploads the meshes of `session` (dropping any others the renderer had).
    ///
    /// Errors: a mesh the renderer refuses.
    pub fn upload(
        gpu: &Gpu,
        renderer: &mut SceneRenderer,
        session: &ViewerSession,
    ) -> Result<SceneMeshes, ViewerError> {
        renderer.clear_meshes();
        let mut skins = Vec::new();
        let mut hulls = Vec::new();
        for (i, c) in session.characters.iter().enumerate() {
            skins.push(renderer.add_mesh(gpu, &c.model.mesh, c.settings.skeleton.bones.len())?);
            let bodies = session.sim.supervisor(i)?.character().bodies.clone();
            hulls.push(renderer.add_mesh(
                gpu,
                &hull_mesh(&session.sim.world, &bodies),
                bodies.len(),
            )?);
        }
        let scenery = scenery_mesh(&session.sim.world);
        let scenery = if scenery.triangles.is_empty() {
            None
        } else {
            Some(renderer.add_mesh(gpu, &scenery, 1)?)
        };
        Ok(SceneMeshes {
            generation: session.generation,
            skinning: vec![Vec::new(); skins.len()],
            hull_skinning: vec![Vec::new(); hulls.len()],
            skins,
            hulls,
            scenery,
            lines: LineList::default(),
            on_top: LineList::default(),
        })
    }

    /// Whether these meshes belong to what the session has loaded now.
    pub fn is_current(&self, session: &ViewerSession) -> bool {
        self.generation == session.generation
    }

    /// The frame of `session` as `view` shows it. Reads the world only.
    ///
    /// Errors: a character whose bodies are gone from the world.
    pub fn frame(
        &mut self,
        session: &ViewerSession,
        view: &ViewState,
    ) -> Result<SceneFrame<'_>, ViewerError> {
        let world = &session.sim.world;
        let mut shadows = Vec::new();
        for (i, c) in session.characters.iter().enumerate() {
            let sup = session.sim.supervisor(i)?;
            let ch = sup.character();
            marionette_rig::ragdoll::skinning_matrices(
                world,
                &ch.ragdoll,
                &c.settings,
                &mut self.skinning[i],
            )?;
            hull_skinning(world, &ch.bodies, &mut self.hull_skinning[i]);
            let com = sup.state().com;
            if com.is_finite() {
                // The shadow fades as the COM rises above the floor.
                let height = com.y - session.floor_y.unwrap_or(0.0);
                shadows.push(BlobShadow {
                    centre: Vec2::new(com.x, com.z),
                    radius: 0.35,
                    darkness: (0.55 * (1.5 / (0.5 + height.max(0.0)))).clamp(0.2, 0.6),
                });
            }
        }
        self.lines.clear();
        self.on_top.clear();
        draw_overlays(
            world,
            &session.sim.physics,
            &session.sim.characters,
            &view.overlays,
            &mut self.lines,
            &mut self.on_top,
        );
        if let Some(sel) = session.selected
            && let Some((entity, _)) = session.body(sel)
        {
            draw_body(world, entity, colors::SELECTED, &mut self.on_top);
        }
        if let Some(d) = &view.drag {
            self.on_top.arrow(d.grab, d.current, colors::SELECTED);
        }
        let mut meshes = Vec::new();
        if let Some(id) = self.scenery {
            meshes.push(DrawMesh {
                mesh: id,
                skinning: std::slice::from_ref(&Mat4::IDENTITY),
                color: SCENERY,
            });
        }
        for i in 0..self.skins.len() {
            if view.overlays.mesh {
                meshes.push(DrawMesh {
                    mesh: self.skins[i],
                    skinning: &self.skinning[i],
                    color: SKIN,
                });
            }
            if view.overlays.hull_solids {
                meshes.push(DrawMesh {
                    mesh: self.hulls[i],
                    skinning: &self.hull_skinning[i],
                    color: HULL,
                });
            }
        }
        Ok(SceneFrame {
            settings: FrameSettings {
                camera: view.camera.camera(),
                floor_y: session.floor_y,
                shadows,
            },
            meshes,
            lines: &self.lines.0,
            overlay_lines: &self.on_top.0,
            viewport: view.viewport,
        })
    }
}
