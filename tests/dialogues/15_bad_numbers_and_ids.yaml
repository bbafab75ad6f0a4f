description: Unknown partner ids, impossible coordinates and sizes, a failure half-way through a plan; the scene never changes.
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: make car 99 blue
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: asset_management, partner_id: "99"}]}}
      - {tool: set_colour, args: {partner_id: "99", colour: blue}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [no partner 99]
      scene_unchanged: true
    rules:  # the offline planner refuses the unknown id itself, before any tool runs
      calls:
        - {tool: reply, args: {text: "There is no car 99 in the scene (partners: none). Nothing was changed."}}
      expect:
        error: false
        reply: [no car 99]
        scene_unchanged: true
  - user: "Partner car 7 is a red SUV at 95.0, 116.3, heading 92 degrees: mark it"
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}, {agent: perspective}, {agent: asset_management}]}}
      - {tool: place_partner_gps, args: {partner_id: "7", lat: 95.0, lon: 116.3}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [lat, "90"]
      scene_unchanged: true
  - user: Car 3 is a van at 39.9571, 116.42, heading 90 degrees
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}, {agent: perspective}, {agent: asset_management}]}}
      - {tool: place_partner_gps, args: {partner_id: "3", lat: 39.9571, lon: 116.42, heading_deg: 90}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [away]
      scene_unchanged: true
  - user: "Car 8 is a white sedan at 39.95712, 116.31071, heading 92 degrees, 47 by 1.9 by 1.7 metres: box it"
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose}, {agent: perspective}, {agent: asset_management}]}}
      - {tool: place_partner_gps, args: {partner_id: "8", lat: 39.95712, lon: 116.31071, heading_deg: 92}}
      - {tool: measure_box, args: {partner_id: "8", length_m: 47, width_m: 1.9, height_m: 1.7}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [length_m]
      scene_unchanged: true
      partner_ids: []
  - user: remove car 12
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: relative_pose, partner_id: "12"}]}}
      - {tool: remove_partner, args: {partner_id: "12"}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [no partner 12]
      scene_unchanged: true
    rules:
      calls:
        - {tool: reply, args: {text: "~There is no car 12 in the scene"}}
      expect:
        error: false
        reply: [no car 12]
        scene_unchanged: true
  - user: stitch the sample street with the homography method
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street, method: homography}}
      - {text: "I cannot do that."}
    expect:
      error: true
      error_contains: [features]
      scene_unchanged: true
      rig: street
