description: A session on a real SQLite file survives a restart (a fresh graph and checkpointer); undo still reaches pre-restart scenes.
checkpointer: sqlite
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 metres: mark it and box it"
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}, {agent: perspective}, {agent: asset_management}]}}
      - {tool: place_partner_gps, args: {partner_id: "7", lat: 39.95712, lon: 116.31071, heading_deg: 92, category: suv, colour: red}}
      - {tool: measure_box, args: {partner_id: "7", length_m: 4.7, width_m: 1.9, height_m: 1.7}}
      - {tool: choose_asset, args: {partner_id: "7", description: red SUV}}
  - restart: true
  - user: make it blue
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: asset_management, partner_id: "7"}]}}
      - {tool: set_colour, args: {partner_id: "7", colour: blue}}
    expect:
      executed: [set_colour]
      partners: {"7": {color: blue, boxed: true, asset: suv}}
      artifacts: [panorama, composite]
  - restart: true
  - user: add a white sedan 30 m ahead and 5 m to the left
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose, partner_id: "8"}, {agent: perspective}, {agent: asset_management}]}}
      - {tool: place_partner_relative, args: {partner_id: "8", ahead_m: 30, left_m: 5}}
      - {tool: measure_box, args: {partner_id: "8"}}
      - {tool: choose_asset, args: {partner_id: "8", description: white sedan}}
    expect:
      partners: {"8": {pixel: not_null}}
  - user: undo
    calls:
      - {tool: undo, args: {steps: 1}}
    expect:
      scene_equals_turn: 3
  - user: undo
    calls:
      - {tool: undo, args: {steps: 1}}
    expect:
      scene_equals_turn: 1
