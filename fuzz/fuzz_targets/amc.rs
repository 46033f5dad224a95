//! Any bytes must give a result or an error from the ASF reader, and from the AMC reader
//! over a fixed valid skeleton: never a panic, a hang or a huge allocation.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mocap_formats::{ReadOptions, amc};

/// A minimal valid skeleton, so mutations of the AMC side reach the motion parser.
const ASF: &[u8] = b":version 1.10\n:name t\n:units\n  mass 1.0\n  length 0.45\n  angle deg\n:root\n  order TX TY TZ RX RY RZ\n  axis XYZ\n  position 0 0 0\n  orientation 0 0 0\n:bonedata\n  begin\n    id 1\n    name a\n    direction 0 1 0\n    length 1\n    axis 0 0 0 XYZ\n    dof rx ry rz\n  end\n:hierarchy\n  begin\n    root a\n  end\n";

fuzz_target!(|data: &[u8]| {
    let _ = amc::read_asf(data, &ReadOptions::default());
    let _ = amc::read_amc(ASF, data, &ReadOptions::default());
});
