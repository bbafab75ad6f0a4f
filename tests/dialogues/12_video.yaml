description: >
  "make a video of the sequence" goes to the Foreground Rendering agent's video tool
  (chatstitch.rendering.video); it needs a panorama and a time sequence beside the rig, and the
  bundled sample has none, so both attempts say why.
requires: [video]
turns:
  - user: make a video of the sequence
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: foreground_rendering, instruction: Make a video of the sequence.}]}
      - {tool: make_video, args: {}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [no surround view]
      scene_unchanged: true
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: now render a video of it at 10 fps
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: foreground_rendering}]}
      - {tool: make_video, args: {fps: 10}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [no time sequence]
      reply: [video]
      scene_unchanged: true
