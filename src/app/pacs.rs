//! File ▸ Open from PACS: a DICOMweb server (saved ones: URL and user name
//! only), a search in the background, the studies and their series; a
//! series opens by its WADO-RS URL like any input, with the status bar's
//! progress and Cancel. The password or token lives in memory only.

use super::Viewer;
use crate::io::LoadError;
use crate::io::dicomweb::{self, Credentials, NetworkOptions, Study, StudyQuery};
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, TryRecvError, channel};
use std::time::Duration;

/// A server the user searched successfully: never its secret.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SavedServer {
    pub url: String,
    pub user: String,
}

/// What persists of the PACS dialog.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct PacsSettings {
    pub servers: Vec<SavedServer>,
    pub connect_timeout_s: f64,
    pub read_timeout_s: f64,
}

impl Default for PacsSettings {
    fn default() -> Self {
        PacsSettings { servers: Vec::new(), connect_timeout_s: 10.0, read_timeout_s: 60.0 }
    }
}

/// The dialog's fields and the search in flight.
#[derive(Default)]
pub struct PacsDialog {
    pub open: bool,
    pub server: String,
    pub user: String,
    /// The password, or the bearer token with `secret_is_token`.
    pub secret: String,
    pub secret_is_token: bool,
    pub patient: String,
    pub modality: String,
    pub study_date: String,
    pub studies: Vec<Study>,
    /// What the last search found, or that one is running.
    pub status: String,
    /// The search running: the server and user it was started with, its answer.
    searching: Option<(SavedServer, SearchAnswer)>,
}

/// Where a search thread sends the studies it found.
type SearchAnswer = Receiver<Result<Vec<Study>, LoadError>>;

impl PacsDialog {
    /// Opens the dialog on the last saved server, the secret from the
    /// environment when the fields hold none.
    pub fn show(&mut self, settings: &PacsSettings) {
        self.open = true;
        if self.server.is_empty()
            && let Some(s) = settings.servers.first()
        {
            (self.server, self.user) = (s.url.clone(), s.user.clone());
        }
        if self.secret.is_empty() {
            match Credentials::from_env() {
                Credentials::Basic { user, password } => {
                    if self.user.is_empty() {
                        self.user = user;
                    }
                    self.secret = password;
                }
                Credentials::Bearer(token) => (self.secret, self.secret_is_token) = (token, true),
                Credentials::None => {}
            }
        }
    }

    fn credentials(&self) -> Credentials {
        match (self.secret_is_token, self.user.trim()) {
            (true, _) if !self.secret.is_empty() => Credentials::Bearer(self.secret.clone()),
            (false, user) if !user.is_empty() => {
                Credentials::Basic { user: user.to_string(), password: self.secret.clone() }
            }
            _ => Credentials::None,
        }
    }

    pub fn is_searching(&self) -> bool {
        self.searching.is_some()
    }
}

/// The network options of the dialog's server: its credentials, the
/// saved timeouts, the viewer's cache.
fn network_of(dialog: &PacsDialog, settings: &PacsSettings, base: &NetworkOptions) -> NetworkOptions {
    NetworkOptions {
        connect_timeout: Duration::from_secs_f64(settings.connect_timeout_s.clamp(1.0, 600.0)),
        read_timeout: Duration::from_secs_f64(settings.read_timeout_s.clamp(1.0, 3600.0)),
        credentials: dialog.credentials(),
        // The dialog's secret goes to its server only, not to the next URL opened.
        credentials_for: crate::io::dicomweb::origin(dialog.server.trim()),
        ..base.clone()
    }
}

/// Starts a search with the dialog's fields.
fn start_search(app: &mut Viewer) {
    let d = &app.pacs;
    let field = |s: &str| Some(s.trim().to_string()).filter(|s| !s.is_empty());
    let study_date = match field(&d.study_date).map(|t| dicomweb::parse_study_date(&t)).transpose() {
        Ok(date) => date,
        Err(why) => {
            app.ui.error = Some(format!("study date {why}"));
            return;
        }
    };
    let query = StudyQuery { patient: field(&d.patient), modality: field(&d.modality), study_date };
    let network = network_of(d, &app.settings.pacs, &app.network);
    let server = d.server.trim().to_string();
    let asked = SavedServer { url: server.clone(), user: d.user.trim().to_string() };
    let (tx, rx) = channel();
    let wake = app.wake.clone();
    std::thread::Builder::new()
        .name("penumbra-pacs-search".into())
        .spawn(move || {
            let _ = tx.send(dicomweb::search(&server, &query, &network));
            wake();
        })
        .expect("spawn a search thread");
    app.pacs.searching = Some((asked, rx));
    app.pacs.status = "searching…".into();
}

/// Collects a finished search: the studies, the server remembered (URL and
/// user), or the error in the error window.
fn poll_search(app: &mut Viewer) {
    let Some((asked, rx)) = &app.pacs.searching else { return };
    let result = match rx.try_recv() {
        Ok(r) => r,
        Err(TryRecvError::Empty) => return,
        Err(TryRecvError::Disconnected) => Err(LoadError::remote(&asked.url, "the search stopped unexpectedly")),
    };
    let Some((saved, _)) = app.pacs.searching.take() else { return };
    match result {
        Ok(studies) => {
            let n = studies.len();
            app.pacs.status = format!("{n} stud{} found", if n == 1 { "y" } else { "ies" });
            app.pacs.studies = studies;
            // The server searched (checked: no credentials in it), not the field's text now.
            app.settings.pacs.servers.retain(|s| s.url != saved.url);
            app.settings.pacs.servers.insert(0, saved);
        }
        Err(e) => {
            app.pacs.status = "the search failed".into();
            app.ui.error = Some(e.to_string());
        }
    }
}

/// Opens a series by its URL with the dialog's credentials.
fn open_series(app: &mut Viewer, url: &str) {
    app.network = network_of(&app.pacs, &app.settings.pacs, &app.network);
    app.pacs.open = false;
    app.open(vec![PathBuf::from(url)], None);
}

pub fn pacs_dialog_ui(app: &mut Viewer, ctx: &egui::Context) {
    poll_search(app);
    if !app.pacs.open {
        return;
    }
    let mut open = true;
    egui::Window::new("Open from PACS").open(&mut open).collapsible(false).default_width(560.0).show(ctx, |ui| {
        server_ui(app, ui);
        ui.separator();
        search_ui(app, ui);
        ui.separator();
        let mut chosen = None;
        egui::ScrollArea::vertical().max_height(320.0).show(ui, |ui| {
            for s in &app.pacs.studies {
                let date = dicomweb::display_date(&s.study_date);
                let head = format!("{} (ID {})  {date}  {}", s.patient_name, s.patient_id, s.description);
                ui.label(egui::RichText::new(head).strong());
                for r in &s.series {
                    ui.horizontal(|ui| {
                        let name =
                            if r.description.is_empty() { r.series_uid.as_str() } else { r.description.as_str() };
                        if ui.button(format!("Open “{name}”")).clicked() {
                            chosen = Some(r.url.clone());
                        }
                        ui.label(format!("{}  {} instances", r.modality, r.instances));
                    });
                }
            }
        });
        if let Some(url) = chosen {
            open_series(app, &url);
        }
    });
    if !open {
        app.pacs.open = false;
    }
}

/// The server, its credentials and timeouts; saved servers to pick.
fn server_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    let (d, settings) = (&mut app.pacs, &mut app.settings.pacs);
    egui::Grid::new("pacs-server").num_columns(2).show(ui, |ui| {
        let label = ui.label("Server");
        ui.horizontal(|ui| {
            ui.add(egui::TextEdit::singleline(&mut d.server).hint_text("https://pacs/dicom-web").desired_width(320.0))
                .labelled_by(label.id);
            let mut forget = None;
            ui.menu_button("Saved", |ui| {
                for (i, s) in settings.servers.iter().enumerate() {
                    ui.horizontal(|ui| {
                        if ui.button(&s.url).clicked() {
                            (d.server, d.user) = (s.url.clone(), s.user.clone());
                            ui.close();
                        }
                        if ui.small_button("✕").on_hover_text("forget this server").clicked() {
                            forget = Some(i);
                        }
                    });
                }
                if settings.servers.is_empty() {
                    ui.label("servers are saved when a search succeeds");
                }
            });
            if let Some(i) = forget {
                settings.servers.remove(i);
            }
        });
        ui.end_row();
        let label = ui.label("User");
        ui.add(egui::TextEdit::singleline(&mut d.user).desired_width(200.0)).labelled_by(label.id);
        ui.end_row();
        let label = ui.label(if d.secret_is_token { "Token" } else { "Password" });
        ui.horizontal(|ui| {
            ui.add(egui::TextEdit::singleline(&mut d.secret).password(true).desired_width(200.0)).labelled_by(label.id);
            ui.checkbox(&mut d.secret_is_token, "bearer token").on_hover_text("kept in memory only, never saved");
        });
        ui.end_row();
        ui.label("Timeouts");
        ui.horizontal(|ui| {
            ui.add(egui::DragValue::new(&mut settings.connect_timeout_s).range(1.0..=600.0).suffix(" s"));
            ui.label("connect,");
            ui.add(egui::DragValue::new(&mut settings.read_timeout_s).range(1.0..=3600.0).suffix(" s"));
            ui.label("each read");
        });
        ui.end_row();
    });
}

/// The filters and the Search button.
fn search_ui(app: &mut Viewer, ui: &mut egui::Ui) {
    let d = &mut app.pacs;
    ui.horizontal(|ui| {
        for (name, field, hint, width) in [
            ("Patient", &mut d.patient, "name or ID", 140.0),
            ("Modality", &mut d.modality, "CT, MR, US", 80.0),
            ("Study date", &mut d.study_date, "YYYYMMDD[-YYYYMMDD]", 150.0),
        ] {
            let label = ui.label(name);
            ui.add(egui::TextEdit::singleline(field).hint_text(hint).desired_width(width)).labelled_by(label.id);
        }
    });
    let mut search = false;
    ui.horizontal(|ui| {
        let ready = !d.server.trim().is_empty() && !d.is_searching();
        search = ui.add_enabled(ready, egui::Button::new("Search")).clicked();
        if d.is_searching() {
            ui.spinner();
        }
        ui.label(&d.status);
    });
    if search {
        start_search(app);
    }
}
