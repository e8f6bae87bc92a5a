// SPDX-License-Identifier: GPL-3.0-or-later
#include "symfilter_common.h"

#ifdef SYMFILTER_MESHLAB_2020
#include <common/interfaces.h>
#define SF_CLASS(x) MeshFilterInterface::x
#else
#include <common/plugins/interfaces/filter_plugin.h>
#define SF_CLASS(x) FilterPlugin::x
#endif

#include <QDir>
#include <QFile>
#include <QFileInfo>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QProcess>
#include <QProcessEnvironment>
#include <QTemporaryDir>
#include <QTextStream>

#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "symfilter_filter_table.h"  // generated at build time

#ifndef SYMFILTER_PYTHON_DEFAULT
#define SYMFILTER_PYTHON_DEFAULT "python3"
#endif

namespace symfilter {

namespace {

typedef CMeshO::ScalarType Real;
const char* META_ATTRIBUTE = "symfilter_meta";
const char* NAME_ATTRIBUTE = "symfilter_layer";  // our layer name (MeshLab's label gets "(1)" suffixes)
const char* VIEWPOINT_COMMENT = "symfilter viewpoint";

// The shortest decimal text that reads back as the same Real (MeshLab 2020.09 holds float32:
// 0.015f is written "0.015", not "0.0149999997").
QString shortest(double value) {
    for (int digits = 1; digits <= 17; ++digits) {
        QString text = QString::number(value, 'g', digits);
        if (Real(text.toDouble()) == Real(value)) return text;
    }
    return QString::number(value, 'g', 17);
}

std::string oneLine(const QString& text) {
    return text.simplified().toStdString();
}

// --- PLY out: the current layer as symfilter reads it (plugin/io.py) -------------------------
bool writePly(MeshModel& mm, const QString& path, QString& error) {
    CMeshO& m = mm.cm;
    std::vector<int> index(m.vert.size(), -1);
    int n = 0;
    for (size_t i = 0; i < m.vert.size(); ++i)
        if (!m.vert[i].IsD()) index[i] = n++;
    bool normals = false;
    for (size_t i = 0; i < m.vert.size() && !normals; ++i)
        normals = !m.vert[i].IsD() && m.vert[i].N().SquaredNorm() > 0;
    bool colors = mm.hasDataMask(MeshModel::MM_VERTCOLOR);
    std::vector<std::string> names, attrs;
    vcg::tri::Allocator<CMeshO>::GetAllPerVertexAttribute<Real>(m, names);
    for (const std::string& name : names) {
        bool plain = !name.empty() && !isdigit((unsigned char)name[0]);
        for (char c : name) plain = plain && (isalnum((unsigned char)c) || c == '_');
        if (plain) attrs.push_back(name);
    }
    std::vector<std::array<int, 3>> faces;
    for (auto& f : m.face)
        if (!f.IsD()) faces.push_back({index[vcg::tri::Index(m, f.V(0))], index[vcg::tri::Index(m, f.V(1))],
                                       index[vcg::tri::Index(m, f.V(2))]});

    QFile file(path);
    if (!file.open(QIODevice::WriteOnly)) {
        error = "cannot write " + path;
        return false;
    }
    QString header = "ply\nformat binary_little_endian 1.0\ncomment written by symfilter's MeshLab plugin\n";
    if (m.shot.IsValid()) {
        auto vp = m.shot.GetViewPoint();
        header += QString("comment %1 %2 %3 %4\n").arg(VIEWPOINT_COMMENT, shortest(vp[0]), shortest(vp[1]), shortest(vp[2]));
    } else {
        // a scan MeshLab loaded from our PLY keeps its viewpoint in the file's header only
        QFile source(mm.fullName());
        if (!mm.fullName().isEmpty() && source.open(QIODevice::ReadOnly)) {
            for (int line = 0; line < 64 && !source.atEnd(); ++line) {
                QString text = QString::fromLatin1(source.readLine(4096)).trimmed();
                if (text.startsWith(QString("comment ") + VIEWPOINT_COMMENT)) header += text + "\n";
                if (text == "end_header") break;
            }
        }
    }
    header += QString("element vertex %1\nproperty double x\nproperty double y\nproperty double z\n").arg(n);
    if (normals) header += "property float nx\nproperty float ny\nproperty float nz\n";
    if (colors) header += "property uchar red\nproperty uchar green\nproperty uchar blue\n";
    for (const std::string& name : attrs) header += QString("property double %1\n").arg(QString::fromStdString(name));
    if (!faces.empty())
        header += QString("element face %1\nproperty list uchar int vertex_indices\n").arg(faces.size());
    header += "end_header\n";
    QByteArray data = header.toLatin1();
    std::vector<CMeshO::PerVertexAttributeHandle<Real>> handles;
    for (const std::string& name : attrs)
        handles.push_back(vcg::tri::Allocator<CMeshO>::FindPerVertexAttribute<Real>(m, name));
    auto put = [&data](const void* p, int size) { data.append(static_cast<const char*>(p), size); };
    for (size_t i = 0; i < m.vert.size(); ++i) {
        const auto& v = m.vert[i];
        if (v.IsD()) continue;
        for (int k = 0; k < 3; ++k) { double x = v.cP()[k]; put(&x, 8); }
        if (normals) for (int k = 0; k < 3; ++k) { float x = v.cN()[k]; put(&x, 4); }
        if (colors) for (int k = 0; k < 3; ++k) { unsigned char c = v.cC()[k]; put(&c, 1); }
        for (auto& h : handles) { double x = h[i]; put(&x, 8); }
    }
    for (const auto& f : faces) {
        unsigned char three = 3;
        put(&three, 1);
        put(f.data(), 12);
    }
    if (file.write(data) != data.size()) {
        error = "cannot write " + path;
        return false;
    }
    return true;
}

// --- PLY in: the bridge's layers (binary little endian, scalar vertex properties) -------------
struct Property { std::string name, type; int offset = 0; };

int typeSize(const std::string& type) {
    static const std::map<std::string, int> sizes = {
        {"char", 1}, {"uchar", 1}, {"int8", 1}, {"uint8", 1}, {"short", 2}, {"ushort", 2}, {"int16", 2},
        {"uint16", 2}, {"int", 4}, {"uint", 4}, {"int32", 4}, {"uint32", 4}, {"float", 4}, {"float32", 4},
        {"double", 8}, {"float64", 8}};
    auto it = sizes.find(type);
    return it == sizes.end() ? 0 : it->second;
}

double readAs(const std::string& type, const char* p) {
    auto get = [p](auto x) { std::memcpy(&x, p, sizeof x); return double(x); };
    if (type == "char" || type == "int8") return get(int8_t());
    if (type == "uchar" || type == "uint8") return get(uint8_t());
    if (type == "short" || type == "int16") return get(int16_t());
    if (type == "ushort" || type == "uint16") return get(uint16_t());
    if (type == "int" || type == "int32") return get(int32_t());
    if (type == "uint" || type == "uint32") return get(uint32_t());
    if (type == "float" || type == "float32") return get(float());
    return get(double());
}

bool readPly(const QString& path, MeshModel& mm, QString& error) {
    QFile file(path);
    if (!file.open(QIODevice::ReadOnly)) { error = "cannot read " + path; return false; }
    QByteArray all = file.readAll();
    int end = all.indexOf("end_header\n");
    if (end < 0) { error = path + ": no end_header"; return false; }
    QStringList lines = QString::fromLatin1(all.left(end)).split('\n');
    long vertices = 0, faces = 0;
    std::vector<Property> props;
    int stride = 0;
    bool inVertex = false, haveViewpoint = false;
    vcg::Point3<Real> viewpoint;
    for (const QString& line : lines) {
        QStringList w = line.split(' ', Qt::SkipEmptyParts);
        if (w.size() >= 3 && w[0] == "element") {
            inVertex = w[1] == "vertex";
            (inVertex ? vertices : faces) = w[2].toLong();
        } else if (w.size() == 3 && w[0] == "property" && inVertex) {
            Property p{w[2].toStdString(), w[1].toStdString(), stride};
            if (!typeSize(p.type)) { error = path + ": unsupported property type " + w[1]; return false; }
            stride += typeSize(p.type);
            props.push_back(p);
        } else if (line.startsWith(QString("comment ") + VIEWPOINT_COMMENT) && w.size() == 6) {
            viewpoint = vcg::Point3<Real>(w[3].toDouble(), w[4].toDouble(), w[5].toDouble());
            haveViewpoint = true;
        }
    }
    const char* data = all.constData() + end + 11;
    if (all.size() - (end + 11) < vertices * stride) { error = path + ": truncated vertex data"; return false; }
    CMeshO& m = mm.cm;
    auto vi = vcg::tri::Allocator<CMeshO>::AddVertices(m, vertices);
    std::map<std::string, const Property*> byName;
    for (const Property& p : props) byName[p.name] = &p;
    auto has = [&byName](const char* name) { return byName.count(name) > 0; };
    std::vector<const Property*> extra;
    static const char* standard[] = {"x", "y", "z", "nx", "ny", "nz", "red", "green", "blue", "alpha"};
    for (const Property& p : props)
        if (std::find_if(std::begin(standard), std::end(standard), [&p](const char* s) { return p.name == s; }) == std::end(standard))
            extra.push_back(&p);
    std::vector<CMeshO::PerVertexAttributeHandle<Real>> handles;
    for (const Property* p : extra)
        handles.push_back(vcg::tri::Allocator<CMeshO>::GetPerVertexAttribute<Real>(m, p->name));
    bool normals = has("nx") && has("ny") && has("nz"), colors = has("red") && has("green") && has("blue");
    for (long i = 0; i < vertices; ++i, ++vi) {
        const char* row = data + i * stride;
        auto value = [row, &byName](const char* name) { const Property* p = byName[name]; return readAs(p->type, row + p->offset); };
        vi->P() = vcg::Point3<Real>(value("x"), value("y"), value("z"));
        if (normals) vi->N() = vcg::Point3<Real>(value("nx"), value("ny"), value("nz"));
        if (colors) vi->C() = vcg::Color4b(value("red"), value("green"), value("blue"), 255);
        for (size_t k = 0; k < extra.size(); ++k) {
            handles[k][*vi] = readAs(extra[k]->type, row + extra[k]->offset);
            if (extra[k]->name == "synthesized") vi->Q() = handles[k][*vi];
        }
    }
    if (faces > 0) {
        const char* p = data + vertices * stride;
        const char* stop = all.constData() + all.size();
        auto fi = vcg::tri::Allocator<CMeshO>::AddFaces(m, faces);
        for (long i = 0; i < faces; ++i, ++fi) {
            if (p + 13 > stop || static_cast<unsigned char>(*p) != 3) { error = path + ": faces must be triangles"; return false; }
            int32_t v[3];
            std::memcpy(v, p + 1, 12);
            for (int k = 0; k < 3; ++k) fi->V(k) = &m.vert[v[k]];
            p += 13;
        }
        vcg::tri::UpdateNormal<CMeshO>::PerFaceNormalized(m);
    }
    int mask = MeshModel::MM_VERTCOORD;
    if (normals) mask |= MeshModel::MM_VERTNORMAL;
    if (colors) mask |= MeshModel::MM_VERTCOLOR;
    // synthesized points as vertex quality 1: Filters > Color > Colorize by vertex quality shows them
    if (has("synthesized")) mask |= MeshModel::MM_VERTQUALITY;
    mm.updateDataMask(mask);
    if (haveViewpoint) {
        // a minimal valid camera: MeshLab keeps a layer's shot, so the viewpoint travels with it
        m.shot.Intrinsics.FocalMm = 1;
        m.shot.Intrinsics.PixelSizeMm = vcg::Point2<Real>(1, 1);
        m.shot.Intrinsics.ViewportPx = vcg::Point2i(1, 1);
        m.shot.Intrinsics.CenterPx = vcg::Point2<Real>(0.5, 0.5);
        m.shot.SetViewPoint(viewpoint);
    }
    vcg::tri::UpdateBounding<CMeshO>::Box(m);
    return true;
}

QString meshText(MeshModel& mm, const char* attribute, const QString& otherwise) {
    auto h = vcg::tri::Allocator<CMeshO>::FindPerMeshAttribute<std::string>(mm.cm, attribute);
    if (!vcg::tri::Allocator<CMeshO>::IsValidHandle(mm.cm, h)) return otherwise;
    return QString::fromStdString(h());
}

void setMeshText(MeshModel& mm, const char* attribute, const QByteArray& text) {
    auto h = vcg::tri::Allocator<CMeshO>::GetPerMeshAttribute<std::string>(mm.cm, attribute);
    h() = text.toStdString();
}

}  // namespace

const SfFilter* filters() { return SF_FILTERS; }
int filterCount() { return SF_FILTER_COUNT; }

QStringList choices(const SfParam& p) {
    return QString::fromUtf8(p.choices).split('\n', Qt::SkipEmptyParts);
}

QString paramText(const SfParam& p, const Value& value) {
    if (std::strcmp(p.type, "choice") == 0) {
        QStringList options = choices(p);
        if (value.isString()) return value.getString();
        int index = value.getInt();
        return index >= 0 && index < options.size() ? options[index] : QString::number(index);
    }
    if (value.isBool()) return value.getBool() ? "true" : "false";
    if (value.isInt()) return QString::number(value.getInt());
    if (value.isFloat()) return shortest(value.getFloat());
    if (value.isString()) return value.getString();
    return QString();
}

QString python() {
    QString chosen = QProcessEnvironment::systemEnvironment().value("SYMFILTER_PYTHON");
    return chosen.isEmpty() ? QString::fromUtf8(SYMFILTER_PYTHON_DEFAULT) : chosen;
}

Outcome run(const SfFilter& f, const QMap<QString, QString>& args, MeshDocument& md) {
    Outcome out;
    MeshModel* source = md.mm();
    if (source == nullptr) { out.error = "no current mesh"; return out; }
    QTemporaryDir work(QDir::tempPath() + "/symfilter-meshlab-XXXXXX");
    if (!work.isValid()) { out.error = "cannot make a temporary folder"; return out; }
    QString input = work.filePath("in.ply"), request = work.filePath("request.json"), output = work.filePath("out");
    if (!writePly(*source, input, out.error)) return out;
    QJsonObject params;
    for (auto it = args.begin(); it != args.end(); ++it) params[it.key()] = it.value();
    QJsonObject req;
    req["params"] = params;
    req["layer"] = meshText(*source, NAME_ATTRIBUTE, source->label());
    req["meta"] = QJsonDocument::fromJson(meshText(*source, META_ATTRIBUTE, "{}").toUtf8()).object();
    QFile reqFile(request);
    if (!reqFile.open(QIODevice::WriteOnly) || reqFile.write(QJsonDocument(req).toJson()) < 0) {
        out.error = "cannot write " + request;
        return out;
    }
    reqFile.close();

    QProcess process;
    QProcessEnvironment env = QProcessEnvironment::systemEnvironment();
    env.remove("LD_LIBRARY_PATH");  // the host's bundled libraries are not the Python's
    process.setProcessEnvironment(env);
    QStringList argv = {"-m", "symfilter.plugin.hosts.bridge", f.name, request, input, output};
    process.start(python(), argv);
    if (!process.waitForStarted(60000)) {
        out.error = QString("cannot start %1 (set SYMFILTER_PYTHON to the Python that has symfilter installed)").arg(python());
        return out;
    }
    process.waitForFinished(-1);
    QString stdoutText = QString::fromUtf8(process.readAllStandardOutput());
    QString stderrText = QString::fromUtf8(process.readAllStandardError());
    for (const QString& line : stdoutText.split('\n', Qt::SkipEmptyParts)) out.log << line;
    if (process.exitStatus() != QProcess::NormalExit || process.exitCode() != 0) {
        QStringList lines = stderrText.trimmed().split('\n', Qt::SkipEmptyParts);
        QString reason = lines.isEmpty() ? QString("exit code %1").arg(process.exitCode()) : lines.last();
        out.error = QString("%1: %2").arg(f.label, QString::fromStdString(oneLine(reason)));
        return out;
    }
    QFile listing(QDir(output).filePath("layers.json"));
    if (!listing.open(QIODevice::ReadOnly)) { out.error = QString("%1: the bridge wrote no layers.json").arg(f.label); return out; }
    QJsonArray layers = QJsonDocument::fromJson(listing.readAll()).object()["layers"].toArray();
    int current = -1;
    for (const QJsonValue& item : layers) {
        QJsonObject layer = item.toObject();
        MeshModel* mm = md.addNewMesh("", layer["name"].toString(), false);
        if (!readPly(QDir(output).filePath(layer["file"].toString()), *mm, out.error)) return out;
        setMeshText(*mm, META_ATTRIBUTE, QJsonDocument(layer["meta"].toObject()).toJson(QJsonDocument::Compact));
        setMeshText(*mm, NAME_ATTRIBUTE, layer["name"].toString().toUtf8());
#ifdef SYMFILTER_MESHLAB_2020
        if (layer["role"].toString() == "aux") mm->visible = false;
#else
        if (layer["role"].toString() == "aux") mm->setVisible(false);
#endif
        else current = mm->id();
    }
    if (current >= 0) md.setCurrentMesh(current);
    out.ok = true;
    return out;
}

}  // namespace symfilter
