description: >
  Malformed and schema-violating tool calls from the LLM: the validation error goes back to it,
  it may retry once, then the user is told. A tool of another agent is refused by the ToolNode.
models: [fake]
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {malformed: plan_tasks, raw: "{\"tasks\": [{\"agent\": "}
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
    expect:
      executed: [stitch_surround_view]
      rig: street
  - user: car 7 is at 39.95712, 116.31071
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose, partner_id: "7"}]}}
      - {tool: place_partner_gps, args: {partner_id: "7", lat: 300, lon: 116.31071}}
      - {tool: place_partner_gps, args: {partner_id: "7", lat: 39.95712, lon: 116.31071, heading_deg: 92}}
    expect:
      executed: [place_partner_gps]
      partners: {"7": {marked: true}}
  - user: box car 7 at 4.7 by 1.9 by 1.7
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: perspective, partner_id: "7"}]}}
      - {tool: measure_box, args: {partner_id: "7", length_m: "long"}}
      - {tool: measure_box, args: {partner_id: "7", length_m: 4.7, depth_m: 2}}
    expect:
      error: true
      error_contains: [depth_m, extra inputs]
      scene_unchanged: true
  - user: make it blue
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: asset_management, partner_id: "7"}]}}
      - {malformed: set_colour, raw: "{\"partner_id\": \"7\", colour"}
      - {malformed: set_colour, raw: "{colour: blue"}
    expect:
      error: true
      error_contains: [malformed]
      scene_unchanged: true
  - user: make it blue
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: asset_management, partner_id: "7"}]}}
      - {tool: stitch_surround_view, args: {rig: street}, intentional: true}
      - {tool: set_colour, args: {partner_id: "7", colour: blue}}
    expect:
      executed: [set_colour]
      partners: {"7": {color: blue}}
  - user: make it red
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: painting}]}}
      - {tool: plan_tasks, args: {tasks: []}}
    expect:
      error: true
      error_contains: [task management]
      scene_unchanged: true
  - user: make it red
    calls:
      - {tool: undo_everything, args: {}, intentional: true}
      - {tool: plan_tasks, args: {tasks: [{agent: asset_management, partner_id: "7"}]}}
      - {tool: set_colour, args: {partner_id: "7", colour: red}}
    expect:
      partners: {"7": {color: red}}
