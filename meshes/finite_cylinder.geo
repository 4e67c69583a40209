// A cylinder of finite length lying on the plane (line contact): radius R, length L along y,
// axis at z = -R, so the top line z = 0 touches the plane; the body is the part z >= -Hb
// (Hb = 0: Hb = R, the upper half; the flat face z = -Hb is the "bottom"), half model y >= 0
// when half = 1 (the end face y = L/2 is free).  Hex mesh: the half disc in the x-z plane meshed with quadrangles
// (lc_contact within r_contact of the top line, lc elsewhere), extruded along y in layers
// of about lc_y (finer towards the end face, where the line contact ends at a sharp edge).
SetFactory("OpenCASCADE");
DefineConstant[
  R = {5e-3, Name "R"}, L = {10e-3, Name "L"},
  lc = {1.5e-3, Name "lc"}, lc_contact = {0.15e-3, Name "lc_contact"},
  r_contact = {1e-3, Name "r_contact"}, lc_y = {0.5e-3, Name "lc_y"}, half = {1, Name "half"},
  Hb = {0, Name "Hb"}
];
hb = Hb > 0 ? Hb : R;
Disk(1) = {0, -R, 0, R};                       // in the x-y plane, turned into the x-z plane
Rotate {{1, 0, 0}, {0, 0, 0}, Pi / 2} { Surface{1}; }
Rectangle(2) = {-R, -hb, 0, 2 * R, hb};         // keep z >= -hb
Rotate {{1, 0, 0}, {0, 0, 0}, Pi / 2} { Surface{2}; }
BooleanIntersection(3) = { Surface{1}; Delete; }{ Surface{2}; Delete; };
y0 = half ? 0 : -L / 2;
Translate {0, y0, 0} { Surface{3}; }
n = Ceil((half ? L / 2 : L) / lc_y);
out[] = Extrude {0, half ? L / 2 : L, 0} { Surface{3}; Layers{n}; Recombine; };
Recombine Surface{3};
Mesh.RecombinationAlgorithm = 3;                 // full-quad blossom
Field[1] = Distance;
Field[1].CurvesList = {};
Field[1].PointsList = {};
Field[2] = MathEval;
Field[2].F = Sprintf("Min(%g, %g + 0.5 * Max(0, Sqrt(x * x + z * z) - %g))", lc, lc_contact, r_contact);
Background Field = 2;
Mesh.MeshSizeExtendFromBoundary = 0;
Mesh.MeshSizeFromPoints = 0;
Mesh.MeshSizeFromCurvature = 0;
e = 1e-6;
bottom() = Surface In BoundingBox{-R - e, -L, -hb - e, R + e, L, -hb + e};
ends() = Surface In BoundingBox{-R - e, -L, -R - e, R + e, L, e};
all() = Abs(CombinedBoundary{ Volume{:}; });
contact() = all();
contact() -= bottom();
cap() = Surface In BoundingBox{-R - e, y0 - e, -R - e, R + e, y0 + e, e};      // face at y = y0
far() = Surface In BoundingBox{-R - e, y0 + (half ? L / 2 : L) - e, -R - e, R + e, y0 + (half ? L / 2 : L) + e, e};
contact() -= cap();
contact() -= far();
Physical Surface("bottom") = {bottom()};
If (half)
  Physical Surface("symmetry") = {cap()};
  Physical Surface("free") = {far()};
Else
  Physical Surface("free") = {cap(), far()};
EndIf
Physical Surface("contact") = {contact()};
Physical Volume("body") = {Volume{:}};
