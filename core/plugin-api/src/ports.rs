//! Typed port handles: [`export_plugin!`](crate::export_plugin) generates
//! one constant per declared port (`ports::joint_state: Input<JointState>`),
//! so that reading or writing a port as the wrong type does not compile.

use core::marker::PhantomData;

/// The message type of a port that takes every type (loggers, monitors):
/// such a port is read with [`Context::read_bytes`](crate::Context::read_bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Any {}

/// An input port of message type `M`.
#[derive(Debug)]
pub struct Input<M> {
    index: u32,
    _m: PhantomData<fn() -> M>,
}

/// An output port of message type `M`.
#[derive(Debug)]
pub struct Output<M> {
    index: u32,
    _m: PhantomData<fn(M)>,
}

macro_rules! handle {
    ($t:ident, $what:literal) => {
        impl<M> $t<M> {
            #[doc = concat!("The ", $what, " numbered `index` in the plugin's port list (what")]
            /// `export_plugin!` generates; by hand, only for C-style tables).
            #[must_use]
            pub const fn new(index: u32) -> Self {
                Self {
                    index,
                    _m: PhantomData,
                }
            }

            /// Its number in the plugin's port list.
            #[must_use]
            pub const fn index(self) -> u32 {
                self.index
            }
        }

        impl<M> Clone for $t<M> {
            fn clone(&self) -> Self {
                *self
            }
        }

        impl<M> Copy for $t<M> {}

        impl<M> From<$t<M>> for u32 {
            fn from(p: $t<M>) -> u32 {
                p.index
            }
        }
    };
}

handle!(Input, "input");
handle!(Output, "output");
