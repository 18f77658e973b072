"""A recorded session shown again: the recorded robots drawn as the live app draws them and posed
at a time (`drawings`), the player with its timeline (`player`), the recorded robots sent again to a robot link (`robots`), the recorded telemetry (`telemetry`) and the static web
page written from a recording (`static_page`)."""
