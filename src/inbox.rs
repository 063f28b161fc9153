//! What arrives from outside the frame: files picked, dropped or typed in
//! a native dialog (the [`Inbox`], drained every frame), and the native
//! dialogs that are open.

/// Open native dialogs (a path to save to or load from).
#[derive(Debug, Default)]
pub struct Dialogs {
    pub save_path: Option<String>,
    /// Where to write the C controller (`.c`; the `.h` goes beside it).
    pub save_c_path: Option<String>,
    /// Where to write the map's PNG.
    pub save_png_path: Option<String>,
    pub open_path: Option<String>,
}

/// Files that arrived asynchronously (browser file picker, dropped files).
pub type Inbox = std::rc::Rc<std::cell::RefCell<Vec<IncomingFile>>>;

#[derive(Clone, Debug)]
pub struct IncomingFile {
    pub name: String,
    pub contents: Result<String, String>,
}
