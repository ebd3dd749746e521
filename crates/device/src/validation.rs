//! Validation-layer messages: a debug messenger that records every warning and
//! error so tests can fail on any of them.

use ash::vk;
use std::ffi::{c_void, CStr};
use std::sync::{Arc, Mutex};

/// Severity of a recorded validation message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// A warning (including performance warnings).
    Warning,
    /// An error: the application broke a rule of the specification.
    Error,
}

/// One message from the validation layer.
#[derive(Debug, Clone)]
pub struct ValidationMessage {
    /// Warning or error.
    pub severity: Severity,
    /// The layer's message id name, e.g. `SYNC-HAZARD-WRITE-AFTER-WRITE`.
    pub id_name: String,
    /// The full text.
    pub text: String,
}

/// Shared, thread-safe record of the messages seen so far.
#[derive(Debug, Default, Clone)]
pub struct ValidationLog {
    messages: Arc<Mutex<Vec<ValidationMessage>>>,
}

impl ValidationLog {
    /// All warnings and errors recorded since creation or the last [`Self::take`].
    pub fn messages(&self) -> Vec<ValidationMessage> {
        self.lock().clone()
    }

    /// Removes and returns the recorded messages.
    pub fn take(&self) -> Vec<ValidationMessage> {
        std::mem::take(&mut *self.lock())
    }

    /// Number of recorded errors.
    pub fn error_count(&self) -> usize {
        self.count(Severity::Error)
    }

    /// Number of recorded warnings.
    pub fn warning_count(&self) -> usize {
        self.count(Severity::Warning)
    }

    fn count(&self, severity: Severity) -> usize {
        self.lock()
            .iter()
            .filter(|m| m.severity == severity)
            .count()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<ValidationMessage>> {
        // A panic while holding the lock leaves a valid Vec; keep using it.
        self.messages.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The pointer handed to Vulkan as user data; valid while `self` lives.
    pub(crate) fn as_user_data(&self) -> *mut c_void {
        Arc::as_ptr(&self.messages) as *mut c_void
    }
}

/// Builds the messenger description that routes messages into `log`.
pub(crate) fn messenger_info(log: &ValidationLog) -> vk::DebugUtilsMessengerCreateInfoEXT<'static> {
    vk::DebugUtilsMessengerCreateInfoEXT::default()
        .message_severity(
            vk::DebugUtilsMessageSeverityFlagsEXT::WARNING
                | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
        )
        .message_type(
            vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
        )
        .pfn_user_callback(Some(on_message))
        .user_data(log.as_user_data())
}

/// The debug messenger's callback: records warnings and errors in the log.
///
/// # Safety
/// Called by Vulkan only: `data` is null or valid for the call, with null or
/// NUL-terminated strings, and `user_data` is null or the pointer from
/// [`ValidationLog::as_user_data`] of a log that outlives the messenger.
unsafe extern "system" fn on_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user_data: *mut c_void,
) -> vk::Bool32 {
    if data.is_null() || user_data.is_null() {
        return vk::FALSE;
    }
    // SAFETY: Vulkan passes a valid callback-data pointer for the duration of
    // the call; user_data is the Arc'd Mutex owned by the context's log,
    // which `Shared` keeps until after the messenger (or instance) is gone.
    // Both are only read, and the Mutex serialises the writers.
    let (data, messages) = unsafe {
        (
            &*data,
            &*(user_data as *const Mutex<Vec<ValidationMessage>>),
        )
    };
    let text = |p: *const std::ffi::c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: the non-null strings of the callback data are
            // NUL-terminated and valid for the call (Vulkan's contract).
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    let message = ValidationMessage {
        severity: if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
            Severity::Error
        } else {
            Severity::Warning
        },
        id_name: text(data.p_message_id_name),
        text: text(data.p_message),
    };
    match message.severity {
        Severity::Error => tracing::error!(target: "vulkan", "{}", message.text),
        Severity::Warning => tracing::warn!(target: "vulkan", "{}", message.text),
    }
    messages
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(message);
    vk::FALSE
}
