description: '"no, the other car" reverts the last turn and re-runs only its steps for the other partner.'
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
  - user: Car 12 is a black van at 39.95716, 116.31058, heading 277 degrees
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}, {agent: perspective}, {agent: asset_management}]}}
      - {tool: place_partner_gps, args: {partner_id: "12", lat: 39.95716, lon: 116.31058, heading_deg: 277, category: van, colour: black}}
      - {tool: measure_box, args: {partner_id: "12"}}
      - {tool: choose_asset, args: {partner_id: "12", description: black van}}
  - user: paint car 7 green
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: asset_management, partner_id: "7"}]}}
      - {tool: set_colour, args: {partner_id: "7", colour: green}}
    expect:
      partners: {"7": {color: green}, "12": {color: black}}
  - user: no, the other car
    calls:
      - tool: plan_tasks
        args: {revert_last: true, tasks: [{agent: asset_management, partner_id: "12", instruction: Paint partner 12 green.}]}
      - {tool: set_colour, args: {partner_id: "12", colour: green}}
    expect:
      executed: [set_colour]
      not_executed: [stitch_surround_view, place_partner_gps, measure_box]
      partners: {"7": {color: red}, "12": {color: green}}
      focus: "12"
  - user: a bit more transparent
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: foreground_rendering, partner_id: "12"}]}}
      - {tool: set_render_style, args: {partner_id: "12", opacity_change: -0.1}}
    expect:
      partners: {"12": {opacity: 0.9}, "7": {opacity: 1.0}}
  - user: undo
    calls:
      - {tool: undo, args: {steps: 1}}
    expect:
      scene_equals_turn: 4
      reply: [undid]
  - user: undo
    calls:
      - {tool: undo, args: {steps: 1}}
    expect:
      scene_equals_turn: 2
